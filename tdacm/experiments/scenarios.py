"""The paper's experiments as data: controllers from flat gain dictionaries, Tests 1-3, the
tuning scenario, the robustness scenarios, and the summary metrics of a run.

Pure and deterministic; the CLI (``tdacm experiment ...``) writes files around these.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from tdacm import metrics as met
from tdacm.buckling import CHAIN_LIMITS_N, SETPOINT_FRACTION
from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.compliant import CompliantParams
from tdacm.control.delay import DelayCompensated
from tdacm.control.laws import (
    CFTSMC,
    CISMC,
    PDPI,
    CFTSMCGains,
    CISMCGains,
    HybridController,
    HybridParams,
    PDPIGains,
)
from tdacm.control.linalg import DampingParams
from tdacm.control.shaping import ThetaParams
from tdacm.errors import ConfigError
from tdacm.experiments import plant as ip
from tdacm.experiments.runner import Scenario, Trace

CONTROLLERS = ("pd_pi", "cismc", "proposed")
"""Names in the order of the paper's table."""

DEFAULT_GAINS: dict[str, dict[str, float]] = {
    "proposed": {"C1_s": 1.0, "C2_s": 0.5, "k_s": 0.02, "C1_f": 1.0, "C2_f": 2.0, "k_f": 2e-5,
                 "Gamma_s": 1e-3, "Gamma_f": 2.0},
    "pd_pi": {"K_p": 1.0, "K_d": 0.0, "K_pf": 5.0, "K_if": 5.0},
    "cismc": {"k_i": 0.5, "k_sigma": 1.0, "eta": 0.01, "k_if": 2.0, "k_sigmaf": 5.0, "eta_f": 0.5},
}
"""Hand-set starting gains (the first candidate of every tuning run)."""

FIXED_PROPOSED = {"M_s": 1.5, "N_s": 0.6, "M_f": 1.2, "N_f": 0.7, "J": 1.0, "Qexp": 1.0,
                  "delta_s": 0.01, "delta_f": 0.2, "lambda_s": 1.0}
"""Exponents and boundary layers of the proposed law held fixed during tuning."""


def make_controller(
    name: str, gains: dict[str, float] | None = None, *, projection: bool = False,
    k_e_hat: float = 1e4, n_lines_max: int = 3, adaptation_sign: str = "lyapunov",
    Q: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0), closing_speed_max: float = 0.0,
    delay_compensation_s: float = 0.0, contact_threshold_N: float = 0.1,
    damping: DampingParams | None = None, compliant: CompliantParams | None = None,
) -> HybridController:
    """A controller from a flat gain dictionary (keys of DEFAULT_GAINS[name]; missing keys take
    the defaults); ``compliant``: the composition for the compliant plant
    (:mod:`tdacm.control.compliant`; None: the law as printed); ``delay_compensation_s`` > 0
    wraps it in the force channel's loop-delay compensation
    (:class:`tdacm.control.delay.DelayCompensated`), which predicts only while f_n is above
    ``contact_threshold_N``; ``damping``: the damped pseudo-inverses of L and J_t
    (default :class:`tdacm.control.linalg.DampingParams`)."""
    if delay_compensation_s < 0.0:
        raise ConfigError(f"delay_compensation_s must be >= 0 s, got {delay_compensation_s}")
    law = _make_law(name, gains, projection=projection, k_e_hat=k_e_hat,
                    n_lines_max=n_lines_max, adaptation_sign=adaptation_sign, Q=Q,
                    closing_speed_max=closing_speed_max, damping=damping, compliant=compliant,
                    contact_threshold=contact_threshold_N if compliant is not None else 0.0)
    if delay_compensation_s == 0.0:
        return law
    return DelayCompensated(law, delay_compensation_s, contact_threshold_N)


def _make_law(
    name: str, gains: dict[str, float] | None, *, projection: bool, k_e_hat: float,
    n_lines_max: int, adaptation_sign: str, Q: tuple[float, ...], closing_speed_max: float,
    damping: DampingParams | None = None, compliant: CompliantParams | None = None,
    contact_threshold: float = 0.0,
) -> HybridController:
    if name not in DEFAULT_GAINS:
        raise ConfigError(f"controller must be one of {list(DEFAULT_GAINS)}, got {name!r}")
    g: dict[str, Any] = {**DEFAULT_GAINS[name], **(gains or {})}
    unknown = set(g) - set(DEFAULT_GAINS[name])
    if unknown:
        raise ConfigError(f"unknown gains for {name}: {sorted(unknown)}")
    hp = HybridParams(k_e_hat=k_e_hat, vision_projection=projection, n_lines_max=n_lines_max,
                      Q=tuple(float(x) for x in Q), closing_speed_max=closing_speed_max,
                      damping=DampingParams() if damping is None else damping,
                      compliant=compliant, contact_threshold=contact_threshold)
    if name == "pd_pi":
        return PDPI(hp, PDPIGains(**g))
    if name == "cismc":
        return CISMC(hp, CISMCGains(**g))
    f = FIXED_PROPOSED
    return CFTSMC(hp, CFTSMCGains(
        theta_s=ThetaParams(C1=g["C1_s"], C2=g["C2_s"], M=f["M_s"], N=f["N_s"], J=f["J"],
                            Qexp=f["Qexp"]),
        theta_f=ThetaParams(C1=g["C1_f"], C2=g["C2_f"], M=f["M_f"], N=f["N_f"], J=f["J"],
                            Qexp=f["Qexp"]),
        k_s=g["k_s"], delta_s=f["delta_s"], k_f=g["k_f"], delta_f=f["delta_f"],
        adaptive=AdaptiveParams(Gamma_s=g["Gamma_s"], Gamma_f=g["Gamma_f"],
                                lambda_s=f["lambda_s"], sign=adaptation_sign),  # type: ignore[arg-type]
    ))


# ------------------------------------------------------------------------------ scenarios

TEST1_CASES = {
    "case1": {"p0_offset": (0.02, -0.001, 0.015), "rotvec0": (0.03, -0.02, 0.08)},
    "case2": {"p0_offset": (-0.025, -0.0005, -0.02), "rotvec0": (-0.04, 0.03, -0.1)},
}
"""Test 1's two initial conditions: camera offset (m, world) and rotation (rad, camera) from
the first desired pose; the probe starts 0.75 and 0.25 mm off the wall."""


def test1(case: str = "case1", duration: float = 25.0) -> Scenario:
    ic: dict[str, Any] = TEST1_CASES[case]
    return Scenario(name=f"test1_{case}", reference="square", duration=duration, **ic)


def test2(duration: float = 25.0) -> Scenario:
    ic: dict[str, Any] = TEST1_CASES["case1"]
    return Scenario(name="test2", reference="infinity", duration=duration, **ic)


def test3() -> Scenario:
    """Test 3: the first 5 s of Test 2's references."""
    return replace(test2(5.0), name="test3")


def tuning_scenario(duration: float = 3.0) -> Scenario:
    """Not an evaluation scenario: other references (:func:`tdacm.trajectories.tuning_reference`),
    another initial condition, and a realistic loop: 30 Hz features with 20 ms latency, a
    20 ms actuator lag and 10 ms of dead time between the controller and the plant (a
    distributed loop on a computer with cores to spare; ``tdacm experiment score`` measures it
    on a log, and the 2-core CI machine shows about 20 ms), so
    that gains are bounded by stability margins rather than by the search box. The lag alone
    does not bound them: on an integrating plant a first-order lag never destabilises a
    proportional loop, and the force gain ran to 220 1/s, which 5 ms of delay turns into a
    limit cycle."""
    return Scenario(name="tune", reference="tune", duration=duration,
                    p0_offset=(-0.012, -0.0008, 0.01), rotvec0=(-0.02, 0.04, -0.06), seed=17,
                    feature_rate=30.0, feature_latency=0.02, command_delay=0.01,
                    plant=ip.IdealPlantParams(actuator_tau=0.02))


def robustness_scenarios(base: Scenario) -> dict[str, Scenario]:
    """The issue's uncertainty list applied to ``base`` (Test 3). k_e_hat is the controller's
    estimate; the plant keeps k_e = 1e4 N/m, so scale the controller, not the scenario."""
    lag = replace(base.plant, actuator_tau=0.03)
    return {
        "nominal": base,
        "k_e_hat-50%": replace(base, k_e_hat=0.5e4),
        "k_e_hat-20%": replace(base, k_e_hat=0.8e4),
        "k_e_hat+20%": replace(base, k_e_hat=1.2e4),
        "k_e_hat+50%": replace(base, k_e_hat=1.5e4),
        "feature_noise": replace(base, feature_noise=2e-3, seed=3),
        "line_dropouts": replace(base, dropouts=((1, 1.0, 2.0), (2, 3.0, 3.5)), dropout_prob=0.02,
                                 seed=4),
        "30Hz+latency": replace(base, feature_rate=30.0, feature_latency=0.04),
        "actuator_lag": replace(base, plant=lag),
        "loop_delay_25ms": replace(base, command_delay=0.025),
        "drift_disturbance": replace(base, disturbance=(0.0, 0.0, 0.0, 0.004, -0.003, 0.0),
                                     disturbance_sin=(0.01, 0.0, 0.0, 0.0, 0.003, 0.0)),
    }


def random_ic_scenarios(base: Scenario, n: int = 20, seed: int = 2024) -> list[Scenario]:
    """n random initial conditions: offsets +-2 cm laterally, 0-1 mm off the wall, +-0.1 rad."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p = (rng.uniform(-0.02, 0.02), -rng.uniform(0.0, 0.001), rng.uniform(-0.02, 0.02))
        r = tuple(rng.uniform(-0.1, 0.1, 3))
        out.append(replace(base, name=f"{base.name}_ic{i}", p0_offset=p, rotvec0=r, seed=100 + i))
    return out


# ------------------------------------------------------------------------------ summaries


def summarize(tr: Trace, *, band_s: float = 0.01, band_f: float = 0.05) -> dict[str, Any]:
    """Every metric of a run: the four indices in both conventions (vision on ||e_s|| and
    element-wise, force), peak and first-impact force, first contact, settling times (||e_s||
    within band_s, |e_f| within band_f of max f_dn) and control effort."""
    f_band = band_f * float(np.max(tr.f_dn))
    return {
        "metrics": met.all_error_metrics(tr.t, tr.E_s, tr.e_f),
        "peak_contact_force_N": met.peak_contact_force(tr.f_n),
        "impact_peak_force_N": met.impact_peak_force(tr.t, tr.f_n),
        "impact_overshoot_N": met.impact_overshoot(tr.t, tr.f_n, tr.f_dn),
        "first_contact_s": met.first_contact_time(tr.t, tr.f_n),
        "settling_time_vision_s": met.settling_time(tr.t, np.nan_to_num(tr.e_s_norm), band_s),
        "settling_time_force_s": met.settling_time(tr.t, tr.e_f, f_band),
        "control_effort": met.control_effort(tr.t, tr.V_cmd),
        "damped_pinv_fraction": float(np.mean(tr.damped)),
        "diverged": tr.diverged,
    }


def steady_state(tr: Trace, t0: float, t1: float) -> dict[str, float]:
    """Mean ||e_s|| and mean f_n, f_dn over [t0, t1) s, and the force error relative to f_dn."""
    w = met.window(tr.t, t0, t1)
    f_mean, fd_mean = float(np.mean(tr.f_n[w])), float(np.mean(tr.f_dn[w]))
    return {
        "e_s_norm_mean": float(np.nanmean(tr.e_s_norm[w])),
        "e_s_norm_max": float(np.nanmax(tr.e_s_norm[w])),
        "f_n_mean_N": f_mean,
        "f_dn_N": fd_mean,
        "force_rel_error": abs(f_mean - fd_mean) / fd_mean,
    }


# ------------------------------------------------------------------------------ full dynamics

FULL_SETPOINT_FRACTION = SETPOINT_FRACTION
"""Test 1's and Test 2's set-point on the full dynamics, as a fraction of the chain's static
critical load (issue 16; :data:`tdacm.buckling.SETPOINT_FRACTION`, which the reference service
uses too)."""

SEED_CHAIN_LIMIT_N = CHAIN_LIMITS_N["seed"]
"""N: the seed rod's pushing-chain critical load, converged over strain bases
(:data:`tdacm.buckling.CHAIN_LIMITS_N`, from ``tdacm model envelope``; docs/envelope.md): 1.103 N,
so the default set-point is 0.83 N. The design notes' small-angle energy model gave 1.33 N; it
leaves out the in-plane fold through the UAV's soft pitch hold that the model finds first."""

FULL_GAINS: dict[str, dict[str, Any]] = {
    "pd_pi": {"k_e_hat": 10.0, "gains": {"K_p": 1.0, "K_d": 0.0, "K_pf": 0.3, "K_if": 2.8}},
    "proposed": {"k_e_hat": 40.0, "gains": {"C1_s": 0.5162980107777554,
                                            "C2_s": 0.1468199402882138,
                                            "k_s": 0.02335004289069805, "Gamma_s": 1e-6,
                                            "C1_f": 0.3, "C2_f": 0.05, "k_f": 0.0,
                                            "Gamma_f": 8.0}},
    "cismc": {"k_e_hat": 600.0, "gains": {"k_i": 0.1, "k_sigma": 1.5, "eta": 0.01, "k_if": 7.5,
                                          "k_sigmaf": 16.0, "eta_f": 0.4}},
}
"""Hand-set gains for the full dynamics (docs/full_dynamics.md, 2026-12-22), one force loop in
each law's coordinates. In contact the UAV cannot move: its velocity PI (k_v 3 1/s, k_i 1
1/s^2) turns a set-point v into a push f = m_est (k_v + k_i/s) v, m_est = 2.36 kg. With a PI
force channel v = (P e_f + I int e_f) / k_e_hat the slow closed-loop pole sits near the UAV's
zero at -k_i/k_v; P/k_e_hat ~ 0.03 m/s/N keeps the direct push m_est k_v P/k_e_hat near 0.2
(more chatters), and I/k_e_hat ~ 0.28 m/s^2/N puts the pair at -0.42 and -1.7 1/s (f_n within
5 % after about 3 s). The proposed law's shaper Theta carries a unit proportional term (J = 1),
hence k_e_hat 40 N/m; CISMC's I = k_if (k_sigmaf + eta_f/phi_f) is at most P^2/4, hence 600.
Vision gains: PD/PI K_p 1, the proposed law's tuned ones, CISMC k_i 0.1, k_sigma 1.5 (its
defaults k_i 0.5, k_sigma 1 settled ||e_s|| to 0.024 only, in the last 2 s before 17 s)."""


def full_controller(name: str, *, option: bool = True,
                    compliant: CompliantParams | None = None,
                    gains: dict[str, float] | None = None) -> HybridController:
    """``name`` with :data:`FULL_GAINS` (or ``gains`` in their place, e.g. tuned ones; the
    k_e_hat stays FULL_GAINS'), the projection variant, J_t damped below 0.2 and, if
    ``option``, the compliant-plant composition (``compliant`` or its defaults for the two
    bending strains of a tendon drive)."""
    from tdacm.experiments.compliant import TENDON_DAMPING

    g = FULL_GAINS[name]
    opt = (compliant or CompliantParams.for_uav_arm(2)) if option else None
    return make_controller(name, g["gains"] if gains is None else gains, projection=True,
                           k_e_hat=g["k_e_hat"], damping=TENDON_DAMPING, compliant=opt)


def test1_full(f_set: float = FULL_SETPOINT_FRACTION * SEED_CHAIN_LIMIT_N, case: str = "case1",
               duration: float = 25.0, hold_corner: bool = False) -> Scenario:
    """Test 1 for the full dynamics: ``f_set`` N (0.75 of the chain limit), 0.5 N after 17 s;
    the controller's k_e_hat comes from :data:`FULL_GAINS`, not from the scenario."""
    return replace(test1(case, duration), name=f"test1_full_{case}", force_levels=(0.5, f_set),
                   hold_corner=hold_corner)


def test2_full(f_set: float = FULL_SETPOINT_FRACTION * SEED_CHAIN_LIMIT_N,
               duration: float = 25.0) -> Scenario:
    """Test 2 for the full dynamics: the sinusoid between 0.2 N and ``f_set`` N."""
    return replace(test2(duration), name="test2_full", force_levels=(0.2, f_set))


def test3_full(f_set: float = FULL_SETPOINT_FRACTION * SEED_CHAIN_LIMIT_N,
               duration: float = 5.0) -> Scenario:
    """Test 3 for the full dynamics: the first ``duration`` s (5) of :func:`test2_full`, the
    sinusoid between 0.2 N and ``f_set`` N (0.75 of the chain limit), Test 1 case 1's initial
    condition; :func:`random_ic_scenarios` draws the same 20 initial conditions from it as from
    :func:`test3`."""
    return replace(test2_full(f_set, duration), name="test3_full")


FULL_TUNING_FORCE_LO_N = 0.4
"""N: the low end of the full dynamics' tuning force sinusoid (its high end is Test 1's
set-point, 0.75 x the chain limit)."""


def tuning_scenario_full(duration: float = 3.0,
                         f_set: float = FULL_SETPOINT_FRACTION * SEED_CHAIN_LIMIT_N) -> Scenario:
    """The tuning scenario on the full dynamics: :func:`tuning_scenario`'s path, initial
    condition and loop, with contact inside the envelope: f_dn a sinusoid between
    :data:`FULL_TUNING_FORCE_LO_N` and ``f_set`` N (0.75 x the chain limit) at
    ``runner.TUNE_FULL_FORCE_OMEGA`` rad/s. Not an evaluation scenario (Tests 1-2 on the full
    dynamics use the square and the lemniscate at other speeds, and other initial poses)."""
    return replace(tuning_scenario(duration), name="tune_full",
                   force_levels=(FULL_TUNING_FORCE_LO_N, f_set))
