"""The paper's experiments as data: controllers from typed gains, Tests 1-3, the
tuning scenario, the robustness scenarios, and the summary metrics of a run.

Pure and deterministic; the CLI (``tdacm experiment ...``) writes files around these.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from tdacm import metrics as met
from tdacm.buckling import CHAIN_LIMITS_N, SETPOINT_FRACTION
from tdacm.control.compliant import CompliantParams
from tdacm.control.gains import (  # re-exported: they moved to the core (tdacm.control.gains)
    CONTROLLERS,
    LawGains,
    full_gains,
    make_controller,
)
from tdacm.control.laws import HybridController
from tdacm.experiments import plant as ip
from tdacm.experiments.runner import Scenario, Trace

__all__ = ["CONTROLLERS", "full_gains", "make_controller"]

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
    estimate (``base.k_e_hat`` scaled); the plant keeps k_e = 1e4 N/m, so scale the
    controller, not the scenario."""
    lag = replace(base.plant, actuator_tau=0.03)
    k = base.k_e_hat
    return {
        "nominal": base,
        "k_e_hat-50%": replace(base, k_e_hat=0.5 * k),
        "k_e_hat-20%": replace(base, k_e_hat=0.8 * k),
        "k_e_hat+20%": replace(base, k_e_hat=1.2 * k),
        "k_e_hat+50%": replace(base, k_e_hat=1.5 * k),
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

def full_controller(name: str, *, option: bool = True,
                    compliant: CompliantParams | None = None,
                    gains: LawGains | Mapping[str, float] | None = None) -> HybridController:
    """``name`` with the full dynamics' gains (:func:`full_gains`, ``<law>_full.yaml``; or
    ``gains`` in their place, e.g. tuned ones; the k_e_hat stays the file's), the projection
    variant, J_t damped below 0.2 and, if ``option``, the compliant-plant composition
    (``compliant`` or its defaults for the two bending strains of a tendon drive)."""
    from tdacm.experiments.compliant import TENDON_DAMPING

    f = full_gains(name)
    opt = (compliant or CompliantParams.for_uav_arm(2)) if option else None
    return make_controller(name, f.model() if gains is None else gains, projection=True,
                           k_e_hat=f.contact_stiffness(), damping=TENDON_DAMPING, compliant=opt)


def test1_full(f_set: float = FULL_SETPOINT_FRACTION * SEED_CHAIN_LIMIT_N, case: str = "case1",
               duration: float = 25.0, hold_corner: bool = False) -> Scenario:
    """Test 1 for the full dynamics: ``f_set`` N (0.75 of the chain limit), 0.5 N after 17 s;
    the controller's k_e_hat comes from its gains file (:func:`full_gains`), not from the
    scenario."""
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
