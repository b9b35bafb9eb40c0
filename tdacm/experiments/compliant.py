"""The same experiments on the model of the sim service: the coupled UAV + GVS arm + wall of
``tdacm.model``, either with its full dynamics driven through the tendon motors
(``dynamics="full"``, :class:`tdacm.actuators.ActuatedPlant`) or kinematically, the paper's
simulation model (``dynamics="kinematic"``, :class:`tdacm.kinematic.KinematicPlant`). The
features are taken in the paper's virtual camera (its unlabelled subsection, ``tdacm.lines.virtual_camera``:
the real camera's origin, zero roll and pitch, the UAV's yaw; the UAV's tilt and the arm's bend
both removed), delivered at the scenario's camera rate and latency, and J_t is that camera's
twist from the model kinematics (``lines.virtual_camera_jacobian``), as in the controller.

The paper's geometry needs the camera about 1/3 m from the wall in contact (its plane
a_p = b_p = 0, c_p = 3, d_p = -1), so the contact point is put on the optical axis
``probe_length`` ahead of the camera (``WallParams.contact_offset`` in the tip frame). The
controllable rates are [v_x, v_y, v_z (world), yaw_rate, q_dot]; the UAV takes the velocity and
yaw rate, the arm takes the strain rates (STRAIN_RATE mode of the tendon drive).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm import trajectories as tr
from tdacm.control.compliant import TENDON_DAMPING as TENDON_DAMPING  # moved to the core
from tdacm.control.compliant import TENDON_STRAINS
from tdacm.control.laws import ControlInputs, HybridController
from tdacm.experiments.runner import (
    HELD_ON_DIVERGE,
    PAPER_PLANE_CAM,
    DeadTime,
    Scenario,
    Trace,
    reference_for,
    trace_arrays,
)
from tdacm.quat import unit_quat_to_R

if TYPE_CHECKING:
    from tdacm.actuators import TendonDriveParams
    from tdacm.safety import SafetySupervisor

Array = NDArray[np.float64]

@dataclass(frozen=True)
class StepView:
    """What a supervisor in the loop sees at one step of :func:`run_model` (its inputs, as the
    bus would carry them): t (s), f_n measured (N, the F/T's push), f_dn (N, the reference),
    s (2N,) the delivered features (virtual camera), p_uav (3,) m world, v_uav (3,) m/s world,
    yaw_rate (rad/s, about world z), q_dot (n_q,) every strain rate (``arm/state.q_dot``)."""

    t: float
    f_n: float
    f_dn: float
    s: Array
    p_uav: Array
    v_uav: Array
    yaw_rate: float
    q_dot: Array


Supervise = Callable[[StepView], "Array | None"]
"""A supervisor in the loop: None lets the law's command through; a (3,) world velocity (m/s)
replaces it for that step by the safe command (UAV at that velocity, zero yaw rate, arm HOLD),
as the controller does on the supervisor's HOLD (zeros) or RETREAT."""


@dataclass(frozen=True)
class StepTaken:
    """One controlled step of :func:`run_model`, handed to its ``on_step`` hook (after the law,
    before the plant moves): the step k and its time t (s), the plant's state (``.model``, the
    coupled system's :class:`tdacm.model.State`; ``.drive``, the tendon motors', on the full
    plant) and the model's observation (:class:`tdacm.model.Observation`), T_w_cam (4, 4) and
    R_w_uav (3, 3) in the world, R_vc_cam (3, 3) the feature camera's rotation from the real
    camera (identity with ``real_camera``), e_s (2N,) the feature error the law saw, the law's
    output (:class:`tdacm.control.laws.ControlOutputs`) and q_dot_cmd (4 + n_q,) the command that
    reaches the plant this step (after the scenario's command delay). For instrumenting a run
    (what an exploration script records) without a copy of the loop."""

    k: int
    t: float
    state: Any
    obs: Any
    T_w_cam: Array
    R_w_uav: Array
    R_vc_cam: Array
    e_s: Array
    out: Any
    q_dot_cmd: Array


OnStep = Callable[[StepTaken], None]


def run_model(
    controller: HybridController, sc: Scenario, preset: str = "seed",
    progress: Callable[[int, int], None] | None = None, dynamics: str = "full",
    strains: Sequence[str] | None = None, ref: tr.Reference | None = None,
    drive: TendonDriveParams | None = None, supervise: Supervise | None = None,
    basis: str | None = None, tendon_inputs: bool = False, real_camera: bool = False,
    plant_overrides: Mapping[str, Any] | None = None, on_step: OnStep | None = None,
) -> Trace:
    """Run ``controller`` on the model plant (``dynamics`` 'full' or 'kinematic') with the
    references of ``sc``: ideal line features (plus ``sc.feature_noise``) captured at
    ``sc.feature_rate`` (None: every step) and delivered ``sc.feature_latency`` s later, force
    from the model's wall contact with ``sc.force_noise``. ``strains``: the strains the law
    commands (names of ``CoupledSystem.strain_coords``, e.g. the bending pair a tendon drive
    actuates); J_t keeps their columns only and the other strain rates are commanded zero
    (None: every strain). ``ref``: references to use instead of ``sc``'s (same sampling);
    ``drive``: the tendon motors (None: :class:`tdacm.actuators.ActuatedPlant`'s default).
    Every step also hands the law the measured controllable rates
    (``ControlInputs.rates_meas``: the UAV's world velocity, its yaw rate about world z and
    the strain rates), which only the compliant option's rate action reads. ``supervise``: a
    supervisor in the loop (:data:`Supervise`), called every step once features are delivered;
    ``Trace.V_cmd`` is zero on the steps it overrides. ``basis``: a named strain basis for the
    plant and the law's model alike (None: the preset's, one constant section).
    ``tendon_inputs``: the law's arm inputs are the directions of ``strains`` the tendons can
    realise (:func:`tdacm.control.compliant.tendon_inputs`, as the controller service does on a
    multi-term basis), instead of every coordinate of ``strains``.

    Diagnostics (docs/full_dynamics.md): ``real_camera`` takes the features and J_t in the real
    camera instead of the virtual one (the arm then bends against the UAV's tilt);
    ``plant_overrides`` are :meth:`tdacm.model.SimParams.updated` arguments applied to the plant
    after the preset and the wall (a ``wall`` entry merges into the wall's); ``on_step`` is
    called on every controlled step with a :class:`StepTaken`."""
    loop = _ModelLoop(controller, sc, preset, dynamics, strains, drive, basis, tendon_inputs,
                      real_camera, plant_overrides)
    return loop.run(reference_for(sc) if ref is None else ref, progress, supervise, on_step)


class _ModelLoop:
    """The plant, the law and the delays of one :func:`run_model`; ``run`` steps them."""

    def __init__(self, controller: HybridController, sc: Scenario, preset: str, dynamics: str,
                 strains: Sequence[str] | None, drive: TendonDriveParams | None,
                 basis: str | None, tendon_inputs: bool, real_camera: bool,
                 plant_overrides: Mapping[str, Any] | None) -> None:
        from tdacm.actuators import ActuatedPlant
        from tdacm.kinematic import KinematicPlant
        from tdacm.model import CoupledSystem, SimParams

        if dynamics not in ("full", "kinematic"):
            raise ValueError(f"dynamics must be 'full' or 'kinematic', got {dynamics!r}")
        base = SimParams.preset(preset)
        T_tip_cam = base.T_tip_cam.matrix()
        contact_tip = T_tip_cam[:3, 3] + T_tip_cam[:3, :3] @ np.array([0.0, 0.0, sc.plant.probe_length])
        over = dict(plant_overrides or {})
        wall = {"contact_offset": tuple(float(x) for x in contact_tip), "k_e": sc.plant.k_e,
                **over.pop("wall", {})}
        params = base.updated(wall=wall, **over)
        if basis is not None:
            params = params.with_basis(basis)
        self.S = S = CoupledSystem(params)
        self.arm = list(range(S.n_q)) if strains is None else list(S.strain_coords(strains))
        self.cols = [0, 1, 2, 3, *(4 + i for i in self.arm)]
        self.A: Array | None = None
        if tendon_inputs:
            from tdacm.control.compliant import tendon_inputs as _tendon_inputs

            self.A = _tendon_inputs(S, tuple(strains or TENDON_STRAINS))
        self.plant: ActuatedPlant | KinematicPlant = (
            ActuatedPlant(S, drive) if dynamics == "full" else KinematicPlant(S))
        self.controller, self.sc, self.real_camera = controller, sc, real_camera
        self.rng = np.random.default_rng(sc.seed)
        self.target = tr.triangle_target()
        self.camera: DeadTime[Array | None] = DeadTime(sc.feature_latency, None)
        self.next_capture = 0.0
        self.period = 0.0 if sc.feature_rate is None else 1.0 / sc.feature_rate
        self.actuator = sc.actuator(4 + S.n_q)

    def _start(self, ref: tr.Reference) -> Any:
        """The plant at rest with the camera (straight arm) at the first desired pose + offset."""
        S, sc = self.S, self.sc
        s0 = S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=np.pi / 2)
        cam0 = S.observe(s0).T_w_cam[:3, 3]
        p_goal = ref.T_w_cam_d[0][:3, 3] + np.asarray(sc.p0_offset)
        return self.plant.initial(p_w_uav=tuple(p_goal - cam0), yaw=np.pi / 2 + float(sc.rotvec0[1]))

    def _features(self, t: float, T_w_cam: Array, R_vc_cam: Array) -> Array | None:
        """The camera: capture at the feature rate (with noise), deliver feature_latency later."""
        sc = self.sc
        if sc.feature_rate is None or t + 1e-12 >= self.next_capture:
            self.next_capture += self.period
            s_cam = tr.project_target(T_w_cam, self.target)
            if sc.feature_noise:
                s_cam = s_cam + self.rng.normal(0.0, sc.feature_noise, s_cam.shape)
            self.camera.put(t, lines.rotate_lines(s_cam, R_vc_cam))
        return self.camera.get(t)

    def _inputs(self, k: int, ref: tr.Reference, ps: Any, e_s: Array, f_meas: float, J: Array,
                R_vc_cam: Array, R_w_uav: Array) -> ControlInputs:
        """The law's inputs: J_t in the feature camera over the commanded columns, the rates."""
        sc, n = self.sc, self.target.n_lines
        L = lines.stack_interaction(ref.s_d[k] - e_s, np.tile(PAPER_PLANE_CAM, (n, 1)))
        w_w = R_w_uav @ np.asarray(ps.model.eta_uav[:3])
        rates = np.concatenate([R_w_uav @ np.asarray(ps.model.eta_uav[3:]), [w_w[2]],
                                np.asarray(ps.model.q_dot)[self.arm]])
        RJ = lines.virtual_camera_jacobian(J, R_vc_cam)
        inp = ControlInputs(dt=sc.dt, e_s=e_s, s_d_dot=ref.s_d_dot[k], L=L, J_t=RJ[:, self.cols],
                            f_n=f_meas, f_dn=float(ref.f_dn[k]), f_dn_dot=float(ref.f_dn_dot[k]),
                            line_ids=tuple(range(n)), rates_meas=rates)
        if self.A is not None:
            A = self.A
            inp = replace(inp, J_t=np.hstack([RJ[:, :4], RJ[:, 4:] @ A]),
                          rates_meas=np.concatenate([rates[:4], A.T @ np.asarray(ps.model.q_dot)]))
        return inp

    def _q_dot(self, q_dot_des: Array) -> Array:
        """The law's command on every controllable rate (uncommanded strains at zero)."""
        q_dot = np.zeros(4 + self.S.n_q)
        if self.A is None:
            q_dot[self.cols] = q_dot_des
        else:
            q_dot[:4], q_dot[4:] = q_dot_des[:4], self.A @ q_dot_des[4:]
        return q_dot

    def _advance(self, ps: Any, safe: Array | None, qd: Array) -> tuple[Any, bool]:
        """One plant step under the (delayed) command or the supervisor's safe state."""
        plant, dt = self.plant, self.sc.dt
        try:
            if safe is not None:  # the supervisor's safe state: arm held, UAV at its velocity
                ps = plant.command(ps, "hold", np.zeros(0), dt)
                return plant.step(ps, np.asarray(safe, dtype=float), 0.0, dt), False
            ps = plant.command(ps, "strain_rate", qd[4:], dt)
            return plant.step(ps, qd[:3], float(qd[3]), dt), False
        except ArithmeticError:
            return ps, True

    def run(self, ref: tr.Reference, progress: Callable[[int, int], None] | None,
            supervise: Supervise | None, on_step: OnStep | None) -> Trace:
        """Step the loop over ``ref``'s samples; stop early when the view is lost."""
        S, sc = self.S, self.sc
        n = self.target.n_lines
        ps = self._start(ref)
        K = ref.t.size
        rec = _Recorder(K, n)
        self.state = self.controller.init_state()
        steps = sc.law_steps_at()
        o: Any = None
        diverged = False
        for k in range(K):
            t = float(ref.t[k])
            obs = S.observe(ps.model)
            T_w_cam, J = S.camera_jacobian(ps.model)
            R_w_uav = unit_quat_to_R(ps.model.quat_w_uav)
            R_vc_cam = np.eye(3) if self.real_camera else lines.virtual_camera_rotation(T_w_cam, R_w_uav)
            s_vc = self._features(t, T_w_cam, R_vc_cam)
            if s_vc is None:  # nothing delivered yet: the arm and the UAV hold
                held = self.plant.command(ps, "hold", np.zeros(0), sc.dt)
                ps = self.plant.step(held, np.zeros(3), 0.0, sc.dt)
                continue
            e_s = lines.feature_error(ref.s_d[k], s_vc)
            f_true = float(obs.f_n)
            f_meas = f_true + (self.rng.normal(0.0, sc.force_noise) if sc.force_noise else 0.0)
            inp = self._inputs(k, ref, ps, e_s, f_meas, J, R_vc_cam, R_w_uav)
            dt = steps.dt_at(k)
            if dt is not None:  # else the law's last output is held (Scenario.law_steps)
                self.state, o = self.controller.step(
                    self.state, inp if dt == sc.dt else replace(inp, dt=dt))
            self.actuator.put(t, self._q_dot(o.q_dot_des))
            qd = self.actuator.get(t)
            safe = None
            if supervise is not None:
                r = inp.rates_meas  # its first four: the UAV's world velocity and yaw rate
                safe = supervise(StepView(
                    t, f_meas, float(ref.f_dn[k]), s_vc, np.asarray(ps.model.p_w_uav, dtype=float),
                    r[:3], float(r[3]), np.asarray(ps.model.q_dot, dtype=float)))
            rec.put(k, e_s, ref.s_d[k] - e_s, o, f_true, f_meas, float(ref.f_dn[k]), safe is None,
                    T_w_cam, float(obs.p))
            if on_step is not None:
                on_step(StepTaken(k, t, ps, obs, T_w_cam, R_w_uav, R_vc_cam, e_s, o, qd))
            ps, diverged = self._advance(ps, safe, qd)
            if progress is not None and k % 200 == 0:
                progress(k, K)
            if diverged or not np.isfinite(rec.out["e_s_norm"][k]) or rec.out["e_s_norm"][k] > 1.0:
                diverged = True
                rec.hold_from(k)
                break
        return Trace(t=ref.t, f_dn=ref.f_dn, p_cam_d=ref.T_w_cam_d[:, :3, 3], s_d=ref.s_d,
                     diverged=diverged, **rec.out)


class _Recorder:
    """The trace arrays of one :func:`run_model`, filled step by step."""

    def __init__(self, K: int, n: int) -> None:
        self.rows = np.arange(2 * n)
        self.n = n
        self.out = trace_arrays(K, n)

    def put(self, k: int, e_s: Array, s_al: Array, o: Any, f_true: float, f_meas: float,
            f_dn: float, passed: bool, T_w_cam: Array, pen: float) -> None:
        """Step k: ``passed`` is False where the supervisor overrode the law (V_cmd zero)."""
        out = self.out
        out["E_s"][k, self.rows] = e_s
        out["s"][k, self.rows] = s_al
        out["e_s_norm"][k] = float(np.linalg.norm(e_s))
        out["n_lines"][k] = self.n
        out["damped"][k] = o.damped
        out["Delta_hat_f"][k] = o.Delta_hat_f
        out["f_n"][k], out["f_n_meas"][k] = f_true, f_meas
        out["e_f"][k] = f_dn - f_true
        out["V_cmd"][k] = o.V_cam_cmd if passed else 0.0
        out["p_cam"][k] = T_w_cam[:3, 3]
        out["pen"][k] = pen

    def hold_from(self, k: int) -> None:
        for key in HELD_ON_DIVERGE:
            self.out[key][k + 1:] = self.out[key][k]


class SupervisorInLoop:
    """:class:`tdacm.safety.SafetySupervisor` as a :data:`Supervise` hook: every step feeds it
    what the bus would (the wrench as the push along the tool axis, the delivered features, the
    UAV's state with its yaw rate, the strain rates, the reference's f_dn), all stamped with the
    run's time (data and supervisor time alike, ns), and obeys its level as the controller does
    (``tdacm.control.core``): OK lets the law through, RETREAT is ``retreat_speed`` (m/s) along
    its retreat direction, anything else a zero-velocity hold. ``levels`` records (t, level)
    and ``reasons`` the reasons of the first trip."""

    def __init__(self, sup: SafetySupervisor, retreat_speed: float = 0.05) -> None:
        self.sup, self.retreat_speed = sup, float(retreat_speed)
        self.levels: list[tuple[float, int]] = []
        self.reasons: tuple[str, ...] = ()
        self.trip_t: float | None = None

    def __call__(self, v: StepView) -> Array | None:
        from tdacm.safety import Level

        ns = round(v.t * 1e9)
        sup = self.sup
        sup.on_reference_force(v.f_dn)
        sup.on_wrench(ns, ns, (0.0, 0.0, 0.0, v.f_n, 0.0, 0.0))
        sup.on_lines(ns, ns, v.s)
        sup.on_vehicle(ns, ns, v.p_uav, v.v_uav, True, v.yaw_rate)
        sup.on_arm(ns, v.q_dot)
        d = sup.evaluate(ns, ns)
        self.levels.append((v.t, int(d.level)))
        if d.latched and self.trip_t is None:
            self.trip_t, self.reasons = v.t, d.reasons
        if d.level == Level.OK:
            return None
        if d.level == Level.RETREAT:
            return self.retreat_speed * np.asarray(d.retreat_direction, dtype=float)
        return np.zeros(3)
