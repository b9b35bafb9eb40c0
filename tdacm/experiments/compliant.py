"""The same experiments on the model of the sim service: the coupled UAV + GVS arm + wall of
``tdacm.model``, either with its full dynamics driven through the tendon motors
(``dynamics="full"``, :class:`tdacm.actuators.ActuatedPlant`) or kinematically, the paper's
simulation model (``dynamics="kinematic"``, :class:`tdacm.kinematic.KinematicPlant`). The
features are taken in the paper's virtual camera (sec. III-E, ``tdacm.lines.virtual_camera``:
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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm import trajectories as tr
from tdacm.control.compliant import TENDON_DAMPING as TENDON_DAMPING  # moved to the core
from tdacm.control.compliant import TENDON_STRAINS
from tdacm.control.laws import ControlInputs, HybridController
from tdacm.experiments.runner import PAPER_PLANE_CAM, DeadTime, Scenario, Trace, reference_for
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


def run_model(
    controller: HybridController, sc: Scenario, preset: str = "seed",
    progress: Callable[[int, int], None] | None = None, dynamics: str = "full",
    strains: Sequence[str] | None = None, ref: tr.Reference | None = None,
    drive: TendonDriveParams | None = None, supervise: Supervise | None = None,
    basis: str | None = None, tendon_inputs: bool = False,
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
    multi-term basis), instead of every coordinate of ``strains``."""
    from tdacm.actuators import ActuatedPlant
    from tdacm.kinematic import KinematicPlant
    from tdacm.model import CoupledSystem, SimParams

    if dynamics not in ("full", "kinematic"):
        raise ValueError(f"dynamics must be 'full' or 'kinematic', got {dynamics!r}")

    base = SimParams.preset(preset)
    T_tip_cam = base.T_tip_cam.matrix()
    probe = sc.plant.probe_length
    contact_tip = T_tip_cam[:3, 3] + T_tip_cam[:3, :3] @ np.array([0.0, 0.0, probe])
    params = base.updated(wall={"contact_offset": tuple(float(x) for x in contact_tip),
                                "k_e": sc.plant.k_e})
    if basis is not None:
        params = params.with_basis(basis)
    S = CoupledSystem(params)
    arm = list(range(S.n_q)) if strains is None else list(S.strain_coords(strains))
    cols = [0, 1, 2, 3, *(4 + i for i in arm)]
    A = None
    if tendon_inputs:
        from tdacm.control.compliant import tendon_inputs as _tendon_inputs

        A = _tendon_inputs(S, tuple(strains or TENDON_STRAINS))
    plant: ActuatedPlant | KinematicPlant = (
        ActuatedPlant(S, drive) if dynamics == "full" else KinematicPlant(S))
    ref = reference_for(sc) if ref is None else ref
    rng = np.random.default_rng(sc.seed)
    target = tr.triangle_target()
    n = target.n_lines
    # place the UAV so that the camera (straight arm) is at the first desired pose + offset
    s0 = S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=np.pi / 2)
    cam0 = S.observe(s0).T_w_cam[:3, 3]
    p_goal = ref.T_w_cam_d[0][:3, 3] + np.asarray(sc.p0_offset)
    ps = plant.initial(p_w_uav=tuple(p_goal - cam0), yaw=np.pi / 2 + float(sc.rotvec0[1]))
    state = controller.init_state()
    K = ref.t.size
    out: dict[str, Array] = {
        "E_s": np.full((K, 2 * n), np.nan), "e_s_norm": np.full(K, np.nan), "f_n": np.zeros(K),
        "f_n_meas": np.zeros(K), "e_f": np.zeros(K), "V_cmd": np.zeros((K, 6)),
        "p_cam": np.zeros((K, 3)), "pen": np.zeros(K), "n_lines": np.zeros(K),
        "damped": np.zeros(K, dtype=bool), "Delta_hat_f": np.zeros(K),
        "Delta_hat_s_norm": np.zeros(K), "s": np.full((K, 2 * n), np.nan),
    }
    diverged = False
    rows = np.arange(2 * n)
    camera: DeadTime[Array | None] = DeadTime(sc.feature_latency, None)
    next_capture = 0.0
    period = 0.0 if sc.feature_rate is None else 1.0 / sc.feature_rate
    actuator = sc.actuator(4 + S.n_q)
    for k in range(K):
        t = float(ref.t[k])
        obs = S.observe(ps.model)
        T_w_cam, J = S.camera_jacobian(ps.model)
        R_w_uav = unit_quat_to_R(ps.model.quat_w_uav)
        R_vc_cam = lines.virtual_camera_rotation(T_w_cam, R_w_uav)
        if sc.feature_rate is None or t + 1e-12 >= next_capture:  # camera: capture
            next_capture += period
            s_cam = tr.project_target(T_w_cam, target)
            if sc.feature_noise:
                s_cam = s_cam + rng.normal(0.0, sc.feature_noise, s_cam.shape)
            camera.put(t, lines.rotate_lines(s_cam, R_vc_cam))
        s_vc = camera.get(t)  # ... and delivery, feature_latency s later
        if s_vc is None:  # nothing delivered yet: the arm and the UAV hold
            ps = plant.step(plant.command(ps, "hold", np.zeros(0), sc.dt), np.zeros(3), 0.0,
                            sc.dt)
            continue
        e_s = lines.feature_error(ref.s_d[k], s_vc)
        s_al = ref.s_d[k] - e_s
        L = lines.stack_interaction(s_al, np.tile(PAPER_PLANE_CAM, (n, 1)))
        f_true = float(obs.f_n)
        f_meas = f_true + (rng.normal(0.0, sc.force_noise) if sc.force_noise else 0.0)
        w_w = R_w_uav @ np.asarray(ps.model.eta_uav[:3])
        rates = np.concatenate([R_w_uav @ np.asarray(ps.model.eta_uav[3:]), [w_w[2]],
                                np.asarray(ps.model.q_dot)[arm]])
        inp = ControlInputs(dt=sc.dt, e_s=e_s, s_d_dot=ref.s_d_dot[k], L=L,
                            J_t=lines.virtual_camera_jacobian(J, R_vc_cam)[:, cols],
                            f_n=f_meas, f_dn=float(ref.f_dn[k]), f_dn_dot=float(ref.f_dn_dot[k]),
                            line_ids=tuple(range(n)), rates_meas=rates)
        if A is not None:
            RJ = lines.virtual_camera_jacobian(J, R_vc_cam)
            inp = replace(inp, J_t=np.hstack([RJ[:, :4], RJ[:, 4:] @ A]),
                          rates_meas=np.concatenate([rates[:4], A.T @ np.asarray(ps.model.q_dot)]))
        state, o = controller.step(state, inp)
        q_dot = np.zeros(4 + S.n_q)
        if A is None:
            q_dot[cols] = o.q_dot_des
        else:
            q_dot[:4], q_dot[4:] = o.q_dot_des[:4], A @ o.q_dot_des[4:]
        actuator.put(t, q_dot)
        qd = actuator.get(t)
        safe = None if supervise is None else supervise(StepView(
            t, f_meas, float(ref.f_dn[k]), s_vc, np.asarray(ps.model.p_w_uav, dtype=float),
            rates[:3], float(rates[3]), np.asarray(ps.model.q_dot, dtype=float)))
        out["E_s"][k, rows] = e_s
        out["s"][k, rows] = s_al
        out["e_s_norm"][k] = float(np.linalg.norm(e_s))
        out["n_lines"][k] = n
        out["damped"][k] = o.damped
        out["Delta_hat_f"][k] = o.Delta_hat_f
        out["f_n"][k], out["f_n_meas"][k] = f_true, f_meas
        out["e_f"][k] = float(ref.f_dn[k]) - f_true
        out["V_cmd"][k] = o.V_cam_cmd if safe is None else 0.0
        out["p_cam"][k] = T_w_cam[:3, 3]
        out["pen"][k] = float(obs.p)
        try:
            if safe is not None:  # the supervisor's safe state: arm held, UAV at its velocity
                ps = plant.command(ps, "hold", np.zeros(0), sc.dt)
                ps = plant.step(ps, np.asarray(safe, dtype=float), 0.0, sc.dt)
            else:
                ps = plant.command(ps, "strain_rate", qd[4:], sc.dt)
                ps = plant.step(ps, qd[:3], float(qd[3]), sc.dt)
        except ArithmeticError:
            diverged = True
        if progress is not None and k % 200 == 0:
            progress(k, K)
        if diverged or not np.isfinite(out["e_s_norm"][k]) or out["e_s_norm"][k] > 1.0:
            diverged = True
            for key in ("E_s", "e_s_norm", "e_f", "f_n", "f_n_meas", "s"):
                out[key][k + 1:] = out[key][k]
            break
    return Trace(t=ref.t, f_dn=ref.f_dn, p_cam_d=ref.T_w_cam_d[:, :3, 3], s_d=ref.s_d,
                 diverged=diverged, **out)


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
