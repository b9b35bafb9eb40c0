# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
"""The same experiments on the model of the sim service: the coupled UAV + GVS arm + wall of
``tdacm.model``, either with its full dynamics driven through the tendon motors
(``dynamics="full"``, :class:`tdacm.actuators.ActuatedPlant`) or kinematically, the paper's
simulation model (``dynamics="kinematic"``, :class:`tdacm.kinematic.KinematicPlant`). J_t comes
from the model kinematics and the features are taken in the virtual camera (UAV roll/pitch
removed), delivered at the scenario's camera rate and latency.

The paper's geometry needs the camera about 1/3 m from the wall in contact (its plane
a_p = b_p = 0, c_p = 3, d_p = -1), so the contact point is put on the optical axis
``probe_length`` ahead of the camera (``WallParams.contact_offset`` in the tip frame). The
controllable rates are [v_x, v_y, v_z (world), yaw_rate, q_dot]; the UAV takes the velocity and
yaw rate, the arm takes the strain rates (STRAIN_RATE mode of the tendon drive).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm import trajectories as tr
from tdacm.control.laws import ControlInputs, HybridController
from tdacm.control.linalg import DampingParams
from tdacm.experiments.runner import PAPER_PLANE_CAM, DeadTime, Scenario, Trace, reference_for
from tdacm.quat import unit_quat_to_R
from tdacm.se3 import exp_so3

Array = NDArray[np.float64]

TENDON_STRAINS = ("bend_y", "bend_z")
"""What a tendon drive actuates (parallel tendons neither twist nor usefully stretch the rod):
on the full dynamics the law commands these strains only (``run_model(strains=...)``)."""
TENDON_DAMPING = DampingParams(sigma_min=0.2, mu_max=0.2)
"""J_t over the bending strains loses the camera roll about the arm axis (singular value 0 on
a straight arm): its pseudo-inverse is damped below 0.2, as in deploy/hil.yaml
(docs/control.md 11)."""


OBS_YAW_CMD = False

def run_model(
    controller: HybridController, sc: Scenario, preset: str = "seed",
    progress: Callable[[int, int], None] | None = None, dynamics: str = "full",
    strains: Sequence[str] | None = None, real_camera: bool = False, drive=None, plant_kw=None,
) -> Trace:
    """Run ``controller`` on the model plant (``dynamics`` 'full' or 'kinematic') with the
    references of ``sc``: ideal line features (plus ``sc.feature_noise``) captured at
    ``sc.feature_rate`` (None: every step) and delivered ``sc.feature_latency`` s later, force
    from the model's wall contact with ``sc.force_noise``. ``strains``: the strains the law
    commands (names of ``CoupledSystem.strain_coords``, e.g. the bending pair a tendon drive
    actuates); J_t keeps their columns only and the other strain rates are commanded zero
    (None: every strain)."""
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
                                "k_e": sc.plant.k_e, **((plant_kw or {}).get("wall", {}))}, **{k_: v_ for k_, v_ in (plant_kw or {}).items() if k_ != "wall"})
    S = CoupledSystem(params)
    arm = list(range(S.n_q)) if strains is None else list(S.strain_coords(strains))
    cols = [0, 1, 2, 3, *(4 + i for i in arm)]
    plant: ActuatedPlant | KinematicPlant = (
        ActuatedPlant(S, drive) if dynamics == "full" else KinematicPlant(S))
    ref = reference_for(sc)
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
        "Delta_hat_s_norm": np.zeros(K), "s": np.full((K, 2 * n), np.nan), "tilt": np.zeros(K), "q": np.zeros((K, 2)), "vu": np.zeros((K, 4)), "es_real": np.full(K, np.nan), "rot_err": np.zeros((K, 3)), "pos_err": np.zeros((K, 3)), "roll": np.zeros(K), "p_uav": np.zeros((K, 3)), "q_ref": np.zeros((K, 2)), "v_uav": np.zeros((K, 3)), "thr_y": np.zeros(K),
    }
    diverged = False
    rows = np.arange(2 * n)
    camera: DeadTime[Array | None] = DeadTime(sc.feature_latency, None)
    next_capture = 0.0
    period = 0.0 if sc.feature_rate is None else 1.0 / sc.feature_rate
    actuator = DeadTime(sc.command_delay, np.zeros(4 + S.n_q))
    qd_prev = np.zeros(4 + S.n_q)
    for k in range(K):
        t = float(ref.t[k])
        obs = S.observe(ps.model)
        T_w_cam, J = S.camera_jacobian(ps.model)
        R_w_uav = unit_quat_to_R(ps.model.quat_w_uav)
        yaw = float(np.arctan2(R_w_uav[1, 0], R_w_uav[0, 0]))
        R_w_cam = T_w_cam[:3, :3]
        # the controller's construction of 2026-12-15 (the arm's bend kept), kept so that the
        # history's runs reproduce; tdacm uses lines.virtual_camera_rotation since 2026-12-22
        R_vc_cam = R_w_cam.T @ R_w_uav @ exp_so3(np.array([0.0, 0.0, yaw])).T @ R_w_cam
        if real_camera:
            R_vc_cam = np.eye(3)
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
        Rb = np.zeros((6, 6))
        Rb[:3, :3] = Rb[3:, 3:] = R_vc_cam
        f_true = float(obs.f_n)
        f_meas = f_true + (rng.normal(0.0, sc.force_noise) if sc.force_noise else 0.0)
        inp = ControlInputs(dt=sc.dt, e_s=e_s, s_d_dot=ref.s_d_dot[k], L=L, J_t=(Rb @ J)[:, cols],
                            f_n=f_meas, f_dn=float(ref.f_dn[k]), f_dn_dot=float(ref.f_dn_dot[k]),
                            line_ids=tuple(range(n)), s=s_al, q_dot_meas=np.concatenate([R_w_uav @ ps.model.eta_uav[3:], [qd_prev[3] if OBS_YAW_CMD else (R_w_uav @ ps.model.eta_uav[:3])[2]], qd_prev[4:][arm]]))
        state, o = controller.step(state, inp)
        q_dot = np.zeros(4 + S.n_q)
        q_dot[cols] = o.q_dot_des
        actuator.put(t, q_dot)
        qd = actuator.get(t)
        qd_prev = qd
        out["E_s"][k, rows] = e_s
        out["s"][k, rows] = s_al
        out["e_s_norm"][k] = float(np.linalg.norm(e_s))
        out["n_lines"][k] = n
        out["damped"][k] = o.damped
        out["Delta_hat_f"][k] = o.Delta_hat_f
        out["f_n"][k], out["f_n_meas"][k] = f_true, f_meas
        out["e_f"][k] = float(ref.f_dn[k]) - f_true
        out["V_cmd"][k] = o.V_cam_cmd
        out["p_cam"][k] = T_w_cam[:3, 3]
        out["pen"][k] = float(obs.p)
        from tdacm.se3 import log_so3 as _log
        Rd = ref.T_w_cam_d[k][:3, :3]
        out["rot_err"][k] = _log(Rd.T @ R_w_cam)
        out["pos_err"][k] = Rd.T @ (T_w_cam[:3, 3] - ref.T_w_cam_d[k][:3, 3])
        out["roll"][k] = float(np.arcsin(np.clip(R_w_uav[2, 1], -1, 1)))
        out["p_uav"][k] = ps.model.p_w_uav
        out["q_ref"][k] = ps.drive.q_ref[arm]
        out["v_uav"][k] = R_w_uav @ ps.model.eta_uav[3:]
        out["tilt"][k] = float(np.arccos(np.clip(R_w_uav[2, 2], -1, 1))) * np.sign(R_w_uav[1, 2])
        out["q"][k] = ps.model.q[arm]
        out["vu"][k] = qd[:4]
        out["es_real"][k] = float(np.linalg.norm(lines.feature_error(ref.s_d[k], tr.project_target(T_w_cam, target))))
        try:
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
    return out, Trace(t=ref.t, f_dn=ref.f_dn, p_cam_d=ref.T_w_cam_d[:, :3, 3], s_d=ref.s_d,
                 diverged=diverged, **{k_: v_ for k_, v_ in out.items() if k_ not in ("tilt","q","vu","es_real","thr_y","rot_err","pos_err","roll","p_uav","q_ref","v_uav")})
