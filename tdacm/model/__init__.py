"""Coupled UAV + tendon-driven continuum arm + wall model (GVS, Renda et al. 2018; paper
eq:main_strain to eq:jacobian_general).

Public API (names are stable; SIM and CONTROL build on them):

Parameters (``tdacm.model.params``, frozen pydantic; presets in ``tdacm/model/presets``)
    SimParams(arm, uav, wall, sensors, T_uav_base, T_tip_cam, T_tip_ft, gravity, dt, theta)
    SimParams.preset("seed" | "experiment"), SimParams.from_yaml(path), SimParams.from_dict(d),
    .with_basis("constant" | "sections3" | "linear" | "quadratic" | "quadratic2" ...),
    .updated(arm={...}, wall={...}) -> validated copy
    ArmParams, BasisParams(strains, sections, gauss_points), Section, UavParams,
    InnerLoopParams, WallParams, SensorParams, Pose(xyz, quat_xyzw).matrix()

System (``tdacm.model.system``)
    S = CoupledSystem(params, fixed_base=False, uav_control=True)
    S.n_q, S.nv (= 6 + n_q), S.labels (names of q), S.K, S.D, S.disc (nodes, weights)
    s = S.initial_state(p_w_uav=(0, -0.75, 1), yaw=pi/2, q=None, quat_w_uav=None, hover=True)
    State(p_w_uav (3,), quat_w_uav (4,) xyzw, eta_uav (6,) [w; v] body, q, q_dot,
          thrust_torque (4,), v_int (3,), yaw_ref, t_ns); s.nu = [eta_uav; q_dot]
    S.state_from(s, q=..., ...) -> copy with fields replaced
    Inputs(v_w_cmd (3,) m/s world, yaw_rate_cmd rad/s, arm_mode "tension" | "displacement",
           arm_values (4,) N or m, W_tip_w (6,) [m; f] external tip wrench, world axes)
    S.step(s, inputs, dt=None) -> State          linearly-implicit, stable at 1 ms in contact
    S.observe(s, inputs=None, rng=None) -> Observation(t_ns, T_w_uav, T_w_base, T_w_tip,
          T_w_cam, T_w_ft, backbone (k, 3), F_ft (6,) [m; f] in ft, p, f_n, tendon_lengths,
          tendon_tensions, V_uav)
    S.mocap(s, rng=None) -> {"uav": T_w_uav, "tip": T_w_tip} with noise
    S.pose(s, frame), S.jacobian(s, frame) (6, nv) body, S.jacobian_dot_nu(s, frame),
    S.jacobian_dot(s, frame); frames: "uav", "arm_base", "tip", "camera", "ft", "contact"
    S.camera_jacobian(s) -> (T_w_cam, J_t (6, 4 + n_q)) per [v_x, v_y, v_z, yaw_rate, q_dot]
    S.terms(s, inputs) -> Terms(M, F, Kt, Dt, energies, p, f_n, ...); S.mass_matrix(s),
    S.coriolis_matrix(s), S.energy(s); S.tendon_lengths(q), S.tendon_jacobian(q),
    S.tendon_rest_lengths; S.backbone(s, n) (n, 3) world

Statics (``tdacm.model.statics``)
    solve_statics(S, T_w_base=None, tensions=(0,)*4, W_tip=(0,)*6, wrench_frame="world",
                  gravity=True, contact=True, q0=None) -> StaticResult(q, T_base_tip,
                  residual, iterations, f_n, p)

Kinematics at arbitrary abscissae: ``tdacm.model.kinematics.poses_at(S, s, X)`` (k, 4, 4).
Discretisation / basis: ``tdacm.model.basis`` (discretise, basis_at, stiffness_diag, ...).
SE(3) helpers are in ``tdacm.se3`` (incl. T, T_dot, dexp); quaternions in ``tdacm.quat``.

Conventions: xi = [kappa_x (torsion), kappa_y, kappa_z (bending), nu_x (extension), nu_y, nu_z];
the backbone runs along arm_base / cross-section x; tendon i at r (0, cos a_i, sin a_i)
(defaults T1 +y, T2 +z, T3 -y, T4 -z); the wall contact is a penalty at the tip contact point
(and, with wall.backbone_contact, at every backbone node), f_n = k_e p + c_e p_dot >= 0.

Speed: the per-step numerics are numba kernels in ``tdacm.model._kernels`` (cache=True: the
first import compiles for ~1 min on a 2-core box, later imports load the cache). The same
source runs as pure numpy with NUMBA_DISABLE_JIT=1 (the tests cross-check both paths).
"""

from tdacm.model.params import (
    ArmParams,
    BasisParams,
    InnerLoopParams,
    Pose,
    Section,
    SensorParams,
    SimParams,
    UavParams,
    WallParams,
)
from tdacm.model.system import CoupledSystem, Inputs, Observation, State, Terms

__all__ = [
    "ArmParams",
    "BasisParams",
    "CoupledSystem",
    "InnerLoopParams",
    "Inputs",
    "Observation",
    "Pose",
    "Section",
    "SensorParams",
    "SimParams",
    "State",
    "Terms",
    "UavParams",
    "WallParams",
]
