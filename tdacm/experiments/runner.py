"""Deterministic closed-loop runner: a controller from :mod:`tdacm.control` against the ideal
velocity plant, with the sensing imperfections of the robustness scenarios.

Everything is pure: a :class:`Scenario` (frozen) and a controller in, a :class:`Trace` of arrays
out; all randomness comes from ``np.random.default_rng(scenario.seed)``. The controller steps at
the physics rate (the force loop runs on every wrench sample); the vision inputs it uses are the
latest line features *delivered* (camera rate and latency), held between frames.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm import trajectories as tr
from tdacm.control.laws import ControlInputs, HybridController, HybridParams
from tdacm.errors import ConfigError
from tdacm.experiments import plant as ip
from tdacm.se3 import exp_so3

Array = NDArray[np.float64]
T = TypeVar("T")

PAPER_PLANE_CAM = (0.0, 0.0, 3.0, -1.0)
"""The paper's approximate plane (a_p, b_p, c_p, d_p) in the camera frame (s4, Simulation Studies)."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    reference: 'square' (Test 1), 'infinity' (Test 2; Test 3 is its first 5 s) or 'tune' (the
    tuning scenario, unlike both). force_switch_time: s, Test 1's step from 2.5 N to 0.5 N.
    p0_offset (3,) m world, rotvec0 (3,) rad (camera frame): initial camera pose relative to the
    reference's first desired pose. k_e_hat: the controller's stiffness estimate (N/m;
    HybridParams' default, the paper's wall).
    feature_noise: std of theta (rad) and rho added per frame; force_noise: N std.
    dropouts: (line id, t0, t1) windows when a line is missing; dropout_prob: per line per frame.
    feature_rate: Hz (None: every step); feature_latency: s. command_delay: s of dead time
    between the controller and the plant (the loop latency of a distributed stack: bus hops and
    a sensor-to-command pass; a first-order lag alone never bounds a gain on an integrator, a
    dead time does). command_delay_schedule: ((t0 s, delay s), ...) sorted by t0, each delay from
    its t0 on (the first also before it); non-empty, it replaces command_delay: the loop delay
    a log shows per window (``score.loop_delay_ms(...)["schedule"]``), which varies with the
    host's load. closing_speed_max: the controllers' cap on the closing speed (m/s, 0: off;
    :class:`tdacm.control.laws.HybridParams`). delay_compensation: the loop delay (s) the
    controllers' force channel compensates (:mod:`tdacm.control.delay`; 0: off).
    disturbance: constant body twist (6,) [w; v] added to the plant, plus ``disturbance_sin``
    (6,) at ``disturbance_freq`` Hz.
    plane: 'paper' (the fixed approximate plane) or 'true' (the wall in the camera frame).
    force_levels: (lo, hi) N or None (the paper's): Test 1 pushes hi, then lo after
    force_switch_time; Test 2's and the tuning reference's sinusoids span [lo, hi].
    hold_corner: Test 1's reference stays at its first corner (s_d constant; short studies of
    the contact alone).
    law_steps: times (s) at which the law steps, its output held in between and its dt the time
    since its previous step (the first step with features always steps); empty: every step.
    A distributed stack's controller steps on the newest wrench when it is free, not on every
    one (``score.law_steps_s`` of its log); the model plant's runner only.
    """

    name: str = "test"
    reference: str = "square"
    force_switch_time: float = 17.0
    duration: float = 25.0
    dt: float = 1e-3
    p0_offset: tuple[float, float, float] = (0.02, -0.001, 0.015)
    rotvec0: tuple[float, float, float] = (0.03, -0.02, 0.08)
    plant: ip.IdealPlantParams = field(default_factory=ip.IdealPlantParams)
    k_e_hat: float = HybridParams.k_e_hat
    feature_noise: float = 0.0
    force_noise: float = 0.005
    dropouts: tuple[tuple[int, float, float], ...] = ()
    dropout_prob: float = 0.0
    feature_rate: float | None = None
    feature_latency: float = 0.0
    command_delay: float = 0.0
    command_delay_schedule: tuple[tuple[float, float], ...] = ()
    closing_speed_max: float = 0.0
    delay_compensation: float = 0.0
    disturbance: tuple[float, ...] = (0.0,) * 6
    disturbance_sin: tuple[float, ...] = (0.0,) * 6
    disturbance_freq: float = 0.2
    plane: str = "paper"
    seed: int = 0
    force_levels: tuple[float, float] | None = None
    hold_corner: bool = False
    law_steps: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.reference not in ("square", "infinity", "tune"):
            raise ConfigError(
                f"reference must be 'square', 'infinity' or 'tune', got {self.reference!r}"
            )
        if self.plane not in ("paper", "true"):
            raise ConfigError(f"plane must be 'paper' or 'true', got {self.plane!r}")
        if self.duration <= 0.0 or self.dt <= 0.0:
            raise ConfigError(f"need duration, dt > 0, got {self.duration}, {self.dt}")
        if not (self.command_delay >= 0.0 and self.feature_latency >= 0.0):
            raise ConfigError("command_delay and feature_latency must be >= 0 s")
        ts = [t for t, _ in self.command_delay_schedule]
        if ts != sorted(ts) or not all(d >= 0.0 for _, d in self.command_delay_schedule):
            raise ConfigError("command_delay_schedule: expected (t0, delay >= 0 s) pieces "
                              f"sorted by t0, got {self.command_delay_schedule}")
        if self.force_levels is not None and not (
                len(self.force_levels) == 2 and 0.0 <= self.force_levels[0] <= self.force_levels[1]):
            raise ConfigError(f"force_levels: expected (lo, hi) with 0 <= lo <= hi N, got "
                              f"{self.force_levels}")

    def law_steps_at(self) -> LawSteps:
        """When this scenario's law steps (:class:`LawSteps`)."""
        return LawSteps(self.law_steps, self.dt)

    def actuator(self, n: int) -> DeadTime[Array]:
        """The dead time between the controller and the plant, for n rates (held at 0)."""
        return DeadTime(self.command_delay, np.zeros(n), self.command_delay_schedule)


class LawSteps:
    """Whether the law steps at step k (``Scenario.law_steps``; every step when empty), and its
    dt (s) there: the time since its previous step, one step for its first."""

    def __init__(self, times: tuple[float, ...], dt: float) -> None:
        self.dt = float(dt)
        self._due = None if not times else {round(t / self.dt) for t in times}
        self._last: int | None = None

    def dt_at(self, k: int) -> float | None:
        """None: the law does not step at k (its output is held); else its dt (s)."""
        if self._due is None:
            return self.dt
        if self._last is not None and k not in self._due:
            return None
        dt = self.dt if self._last is None else (k - self._last) * self.dt
        self._last = k
        return dt


class DeadTime(Generic[T]):
    """A pure delay of ``delay_s`` on a sampled signal: ``put(t, x)`` then ``get(t)`` returns
    the newest x put at or before t - delay_s (``initial`` before any). Commands to the plant
    and camera features to the controller both go through one.

    ``schedule`` ((t0, delay), ...) sorted by t0: a sample put at t is delayed by the piece in
    force at t (the first piece's before its t0) instead of ``delay_s``. Samples leave in the
    order they were put, as through a queue: when the delay drops, the newer samples wait for
    the older ones, so nothing is delivered out of order."""

    def __init__(self, delay_s: float, initial: T,
                 schedule: tuple[tuple[float, float], ...] = ()) -> None:
        self.delay = float(delay_s)
        self._t0 = [float(t) for t, _ in schedule]
        self._delays = [float(d) for _, d in schedule]
        self._q: deque[tuple[float, T]] = deque()
        self._out = initial

    def delay_at(self, t: float) -> float:
        """The delay (s) of a sample put at t."""
        if not self._t0:
            return self.delay
        return self._delays[max(bisect.bisect_right(self._t0, t + 1e-12) - 1, 0)]

    def put(self, t: float, x: T) -> None:
        self._q.append((t + self.delay_at(t), x))

    def get(self, t: float) -> T:
        while self._q and self._q[0][0] <= t + 1e-12:
            self._out = self._q.popleft()[1]
        return self._out


@dataclass(frozen=True)
class Trace:
    """Arrays of one run, K samples at t (s): E_s (K, 2N) NaN where a line is missing, e_s_norm,
    f_n (true, N), f_n_meas, f_dn, e_f (true), V_cmd (K, 6), p_cam (K, 3) m world, p_cam_d,
    pen (K,) m, n_lines (K,), damped (K,) bool, Delta_hat_f (K,), Delta_hat_s_norm (K,),
    s (K, 2N), s_d (K, 2N)."""

    t: Array
    E_s: Array
    e_s_norm: Array
    f_n: Array
    f_n_meas: Array
    f_dn: Array
    e_f: Array
    V_cmd: Array
    p_cam: Array
    p_cam_d: Array
    pen: Array
    n_lines: Array
    damped: Array
    Delta_hat_f: Array
    Delta_hat_s_norm: Array
    s: Array
    s_d: Array
    diverged: bool = False


DIVERGED_E_S = 1.0
"""||e_s|| beyond which a run is stopped as diverged (features far off the target)."""
DIVERGED_F_N = 500.0
"""N: a normal force beyond which a run is stopped as diverged."""


TUNE_FULL_FORCE_OMEGA = 1.0
"""rad/s: the tuning reference's force sinusoid when the scenario sets force_levels (the full
dynamics' tuning scenario): their force loop's poles sit near -0.4 and -1.7 1/s (docs/
full_dynamics.md), so 2.3 rad/s would only measure the loop's bandwidth."""


def reference_for(sc: Scenario) -> tr.Reference:
    """The sampled references of ``sc`` (cached: they depend on reference, duration, dt only)."""
    return _reference(sc.reference, sc.duration, sc.dt, sc.force_switch_time, sc.force_levels,
                      sc.hold_corner)


@lru_cache(maxsize=16)
def _reference(kind: str, duration: float, dt: float, t_switch: float,
               levels: tuple[float, float] | None = None, hold: bool = False) -> tr.Reference:
    t = np.arange(round(duration / dt) + 1, dtype=np.float64) * dt
    if kind == "square":
        lo, hi = (0.5, 2.5) if levels is None else levels
        return tr.square_reference(t, phase=1e9 if hold else 6.25, t_switch=t_switch, f_hi=hi,
                                   f_lo=lo)
    if kind == "tune":
        if levels is None:
            return tr.tuning_reference(t)
        return tr.tuning_reference(t, force_range=levels, force_omega=TUNE_FULL_FORCE_OMEGA)
    return tr.infinity_reference(t, force_range=levels)


def initial_pose(sc: Scenario, ref: tr.Reference) -> Array:
    T = ref.T_w_cam_d[0].copy()
    T[:3, 3] += np.asarray(sc.p0_offset)
    T[:3, :3] = T[:3, :3] @ exp_so3(np.asarray(sc.rotvec0))
    return T


FeatureSource = Callable[[Array, float], tuple[Array, tuple[int, ...]]]
"""features(T_w_cam, t) -> (s (2N,) in line-id order, NaN rows allowed, ids present)."""


HELD_ON_DIVERGE = ("E_s", "e_s_norm", "e_f", "f_n", "f_n_meas", "s")
"""The channels a stopped (diverged) run carries from its last step to the end."""


def trace_arrays(K: int, n: int) -> dict[str, Array]:
    """The per-step arrays of a :class:`Trace` of K steps and n lines, before the run fills
    them (NaN where a line or the view is missing)."""
    return {
        "E_s": np.full((K, 2 * n), np.nan), "e_s_norm": np.full(K, np.nan), "f_n": np.zeros(K),
        "f_n_meas": np.zeros(K), "e_f": np.zeros(K), "V_cmd": np.zeros((K, 6)),
        "p_cam": np.zeros((K, 3)), "pen": np.zeros(K), "n_lines": np.zeros(K),
        "damped": np.zeros(K, dtype=bool), "Delta_hat_f": np.zeros(K),
        "Delta_hat_s_norm": np.zeros(K), "s": np.full((K, 2 * n), np.nan),
    }


Delivered = tuple[Array, tuple[int, ...]]
"""Features as the camera delivers them: s (2N,) and the ids of the lines it saw."""


class _Camera:
    """Capture at the scenario's rate (the ideal projection with noise and dropouts, or a
    :data:`FeatureSource`), delivery ``feature_latency`` s later."""

    def __init__(self, sc: Scenario, features: FeatureSource | None, rng: np.random.Generator) -> None:
        self.sc, self.features, self.rng = sc, features, rng
        self.target = tr.triangle_target()
        self.dead: DeadTime[Delivered | None] = DeadTime(sc.feature_latency, None)
        self.next_capture = 0.0
        self.period = 0.0 if sc.feature_rate is None else 1.0 / sc.feature_rate

    def _ideal(self, T_w_cam: Array, t: float) -> Delivered:
        sc, n = self.sc, self.target.n_lines
        s_true = tr.project_target(T_w_cam, self.target)
        s_meas = s_true
        if sc.feature_noise:
            s_meas = s_true + self.rng.normal(0.0, sc.feature_noise, s_true.shape)
        ids = [i for i in range(n) if not any(j == i and a <= t < b for j, a, b in sc.dropouts)]
        if sc.dropout_prob > 0.0:
            keep = self.rng.random(n) >= sc.dropout_prob
            ids = [i for i in ids if keep[i]]
        return s_meas, tuple(ids)

    def __call__(self, T_w_cam: Array, t: float) -> Delivered | None:
        if self.sc.feature_rate is None or t + 1e-12 >= self.next_capture:
            self.next_capture += self.period
            if self.features is not None:
                s_meas, ids_f = self.features(T_w_cam, t)
                self.dead.put(t, (s_meas, tuple(ids_f)))
            else:
                self.dead.put(t, self._ideal(T_w_cam, t))
        return self.dead.get(t)


def _servo(controller: HybridController, state: Any, sc: Scenario, ref: tr.Reference, k: int,
           delivered: Delivered, T_w_cam: Array, f_meas: float, out: dict[str, Array]) -> tuple[Any, Array]:
    """One law step on the delivered lines; records its channels at k; (state, V_cmd)."""
    s_m, ids_d = delivered
    rows = np.array([[2 * i, 2 * i + 1] for i in ids_d]).ravel()
    e_s = lines.feature_error(ref.s_d[k, rows], s_m[rows])
    s_vis = ref.s_d[k, rows] - e_s  # s on s_d's branch (theta within pi of s_d's)
    planes = (
        np.tile(PAPER_PLANE_CAM, (len(ids_d), 1)) if sc.plane == "paper"
        else tr.planes_in_camera(T_w_cam, len(ids_d))
    )
    L = lines.stack_interaction(s_vis, planes)
    inp = ControlInputs(
        dt=sc.dt, e_s=e_s, s_d_dot=ref.s_d_dot[k, rows], L=L, J_t=None, f_n=f_meas,
        f_dn=float(ref.f_dn[k]), f_dn_dot=float(ref.f_dn_dot[k]), line_ids=tuple(ids_d),
    )
    state, o = controller.step(state, inp)
    out["E_s"][k, rows] = e_s
    out["s"][k, rows] = s_vis
    out["e_s_norm"][k] = float(np.linalg.norm(e_s))
    out["n_lines"][k] = len(ids_d)
    out["damped"][k] = o.damped
    out["Delta_hat_f"][k] = o.Delta_hat_f
    out["Delta_hat_s_norm"][k] = float(np.linalg.norm(o.Delta_hat_s))
    return state, o.q_dot_des


def run(
    controller: HybridController, sc: Scenario, ref: tr.Reference | None = None,
    progress: Callable[[int, int], None] | None = None, features: FeatureSource | None = None,
) -> Trace:
    """Run ``controller`` on ``sc``; ``progress(k, K)`` is called every 1000 steps if given.

    ``features`` replaces the ideal projection (noise and dropouts of ``sc`` then do not apply;
    its rate and latency still do): e.g. rendering + a line extractor."""
    if sc.law_steps:
        raise ConfigError("law_steps: the model plant's runner only (run_model)")
    ref = ref or reference_for(sc)
    rng = np.random.default_rng(sc.seed)
    K = ref.t.size
    plant = ip.initial_state(initial_pose(sc, ref))
    state = controller.init_state()
    dist0, dist1 = np.asarray(sc.disturbance, float), np.asarray(sc.disturbance_sin, float)
    out = trace_arrays(K, tr.triangle_target().n_lines)
    camera = _Camera(sc, features, rng)
    actuator = sc.actuator(6)
    diverged = False
    for k in range(K):
        t = float(ref.t[k])
        delivered = camera(plant.T_w_cam, t)  # drawn before the force noise (the seed's order)
        f_true = ip.normal_force(sc.plant, plant)
        f_meas = f_true + (rng.normal(0.0, sc.force_noise) if sc.force_noise else 0.0)
        V_cmd = np.zeros(6)
        if delivered is not None and len(delivered[1]) > 0:
            state, V_cmd = _servo(controller, state, sc, ref, k, delivered, plant.T_w_cam, f_meas, out)
        out["f_n"][k], out["f_n_meas"][k] = f_true, f_meas
        out["e_f"][k] = float(ref.f_dn[k]) - f_true
        out["V_cmd"][k] = V_cmd
        out["p_cam"][k] = plant.T_w_cam[:3, 3]
        out["pen"][k] = ip.penetration(sc.plant, plant.T_w_cam)
        V_dist = dist0 + dist1 * np.sin(2.0 * np.pi * sc.disturbance_freq * t)
        actuator.put(t, V_cmd)
        plant = ip.step(sc.plant, plant, actuator.get(t), sc.dt,
                        V_dist if np.any(V_dist) else None)
        if progress is not None and k % 1000 == 0:
            progress(k, K)
        if not (out["e_s_norm"][k] <= DIVERGED_E_S or np.isnan(out["e_s_norm"][k])) or not (
            f_true <= DIVERGED_F_N
        ):
            diverged = True
            for key in HELD_ON_DIVERGE:
                out[key][k + 1:] = out[key][k]
            break
    return Trace(
        t=ref.t, f_dn=ref.f_dn, p_cam_d=ref.T_w_cam_d[:, :3, 3], s_d=ref.s_d, diverged=diverged,
        **out,
    )
