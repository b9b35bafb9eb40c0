"""ControllerCore: stamp-driven, deterministic, modes and limits, and a closed loop through it
on a UAV-mounted camera (4 controllable rates: world velocity and yaw rate)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm import lines
from tdacm import trajectories as trj
from tdacm.control import core as cc
from tdacm.control.gains import PDPIGainModel
from tdacm.control.laws import ControlInputs
from tdacm.experiments.plant import IdealPlantParams, normal_force
from tdacm.experiments.plant import initial_state as plant_state
from tdacm.experiments.scenarios import make_controller
from tdacm.se3 import Ad, coAd, exp_so3

MS = 1_000_000


def _quat_z(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def _core(**kw: object) -> cc.ControllerCore:
    ctrl = make_controller("pd_pi", PDPIGainModel(K_p=2.0, K_pf=20.0, K_if=20.0), projection=True)
    return cc.ControllerCore(cc.CoreParams(controller=ctrl, law="pd_pi", auto_start=True, **kw))


def _reference() -> cc.ReferenceEvent:
    ref = trj.square_reference(np.array([0.0]))
    return cc.ReferenceEvent(0, (0, 1, 2), ref.s_d[0], np.zeros(6), 2.5, 0.0)


class _Rig:
    """UAV at yaw pi/2 carrying a forward camera (T_uav_cam = R_LEVEL), probe on the optical
    axis; integrates world velocity and yaw rate."""

    def __init__(self, offset: tuple[float, float, float]) -> None:
        self.p = np.array([0.0, -1.0 / 3.0, 0.0]) + np.asarray(offset)
        self.yaw = np.pi / 2 + 0.05
        self.plant = IdealPlantParams()

    def T_w_cam(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = exp_so3(np.array([0.0, 0.0, self.yaw])) @ lines.R_LEVEL_CAM_FORWARD
        T[:3, 3] = self.p
        return T

    def events(self, t_ns: int) -> list[cc.Event]:
        T = self.T_w_cam()
        s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
        f = normal_force(self.plant, plant_state(T))
        return [cc.VehicleEvent(t_ns, self.p.copy(), _quat_z(self.yaw)),
                cc.LinesEvent(t_ns, (0, 1, 2), s),
                cc.WrenchEvent(t_ns, np.array([0, 0, 0, 0, 0, f]))]

    def apply(self, cmd: cc.VehicleCmd, dt: float) -> None:
        if not cmd.hold:
            self.p = self.p + dt * cmd.velocity_w
            self.yaw += dt * cmd.yaw_rate


def _loop(core: cc.ControllerCore, rig: _Rig, n: int) -> list[cc.Output]:
    outs: list[cc.Output] = list(core.step(_reference()))
    for k in range(1, n + 1):
        for ev in rig.events(k * MS):
            o = core.step(ev)
            outs.extend(o)
            for c in o:
                if isinstance(c, cc.VehicleCmd):
                    last = c
        rig.apply(last, 1e-3)
    return outs


def test_closed_loop_through_core_converges() -> None:
    rig = _Rig((0.01, -0.0005, -0.008))
    outs = _loop(_core(), rig, 2500)
    st = [o for o in outs if isinstance(o, cc.Status)]
    assert st[-1].mode == "contact"
    assert np.linalg.norm(st[-1].e_s) < 0.01
    assert abs(st[-1].e_f) < 0.05 * 2.5


def test_core_is_deterministic_and_matches_the_law() -> None:
    outs = [_loop(_core(), _Rig((0.01, -0.0005, -0.008)), 50) for _ in range(2)]
    a = np.concatenate([o.q_dot_des for o in outs[0] if isinstance(o, cc.Status)])
    b = np.concatenate([o.q_dot_des for o in outs[1] if isinstance(o, cc.Status)])
    np.testing.assert_array_equal(a, b)
    # 1 ms: lines before any wrench -> hold; wrench -> "starting"; the first law step is the
    # lines message at 2 ms:
    # compare it with the law called directly on the same inputs
    core = _core()
    rig = _Rig((0.01, -0.0005, -0.008))
    core.step(_reference())
    for ev in rig.events(1 * MS):
        outs = core.step(ev)
    assert next(o for o in outs if isinstance(o, cc.Status)).reason == "starting"
    veh, ln, _ = rig.events(2 * MS)
    core.step(veh)
    got = next(o for o in core.step(ln) if isinstance(o, cc.Status))
    ref = _reference()
    e_s = lines.feature_error(ref.s_d, ln.s.ravel())
    L = lines.stack_interaction(ref.s_d - e_s, cc.PAPER_PLANE_CAM)
    law = core.params.controller
    inp = ControlInputs(dt=1e-3, e_s=e_s, s_d_dot=np.zeros(6), L=L, J_t=None, f_n=0.0, f_dn=2.5,
                        f_dn_dot=0.0, line_ids=(0, 1, 2))
    _, o = law.step(law.init_state(), inp)
    assert got.trigger == "lines"
    np.testing.assert_array_equal(got.q_dot_des, o.q_dot_des)


def test_idle_until_start_and_stop() -> None:
    ctrl = make_controller("pd_pi")
    core = cc.ControllerCore(cc.CoreParams(controller=ctrl))
    rig = _Rig((0.0, -0.001, 0.0))
    core.step(_reference())
    outs = [o for ev in rig.events(MS) for o in core.step(ev)]
    assert all(o.hold for o in outs if isinstance(o, cc.VehicleCmd))
    assert [o.mode for o in outs if isinstance(o, cc.Status)][-1] == "idle"
    core.step(cc.OperatorEvent(MS, "START"))
    outs = [o for k in (2, 3) for ev in rig.events(k * MS) for o in core.step(ev)]
    assert [o.mode for o in outs if isinstance(o, cc.Status)][-1] in ("free_flight", "approach")
    assert any(isinstance(o, cc.VehicleCmd) and not o.hold for o in outs)
    outs = core.step(cc.OperatorEvent(3 * MS, "STOP"))
    assert any(isinstance(o, cc.VehicleCmd) and o.hold for o in outs)


def test_force_limit_latches_safe_until_reset() -> None:
    core = _core(force_limit_N=5.0)
    rig = _Rig((0.0, -0.001, 0.0))
    core.step(_reference())
    for k in (1, 2):
        for ev in rig.events(k * MS):
            core.step(ev)
    outs = core.step(cc.WrenchEvent(3 * MS, np.array([0, 0, 0, 0, 0, 7.0])))
    st = next(o for o in outs if isinstance(o, cc.Status))
    assert st.mode == "safe" and "limit" in st.reason
    outs = core.step(cc.WrenchEvent(4 * MS, np.array([0, 0, 0, 0, 0, 1.0])))
    assert next(o for o in outs if isinstance(o, cc.Status)).mode == "safe"  # latched
    core.step(cc.OperatorEvent(4 * MS + 1, "RESET_SAFETY"))
    outs = [o for k in (5, 6) for ev in rig.events(k * MS) for o in core.step(ev)]
    assert [o for o in outs if isinstance(o, cc.Status)][-1].mode != "safe"


def test_stale_wrench_and_retreat() -> None:
    core = _core()
    rig = _Rig((0.0, -0.001, 0.0))
    core.step(_reference())
    for k in (1, 2):
        for ev in rig.events(k * MS):
            core.step(ev)
    # lines keep coming, the wrench stops: 25 ms later the core is safe
    outs = core.step(cc.LinesEvent(27 * MS, (0, 1, 2), rig.events(27 * MS)[1].s))
    st = next(o for o in outs if isinstance(o, cc.Status))
    assert st.mode == "safe" and "stale wrench" in st.reason
    outs = core.step(cc.SafetyEvent(27 * MS, 2))
    outs = core.step(cc.LinesEvent(28 * MS, (0, 1, 2), rig.events(28 * MS)[1].s))
    v = next(o for o in outs if isinstance(o, cc.VehicleCmd))
    # retreat: along -optical axis = -y in world
    np.testing.assert_allclose(v.velocity_w, [0.0, -0.05 * np.cos(0.05), 0.05 * 0.0], atol=3e-3)
    # with the supervisor's direction (the wall normal, world) the retreat follows it exactly
    core.step(cc.SafetyEvent(29 * MS, 2, (0.6, -0.8, 0.0)))
    outs = core.step(cc.LinesEvent(30 * MS, (0, 1, 2), rig.events(30 * MS)[1].s))
    v = next(o for o in outs if isinstance(o, cc.VehicleCmd))
    np.testing.assert_allclose(v.velocity_w, [0.03, -0.04, 0.0], atol=1e-12)


def test_normal_force_from_wrench_through_coadjoint() -> None:
    """A push of 3 N along the tool axis in `ft`, sensor rotated and offset from the tip."""
    T_tip_ft = np.eye(4)
    T_tip_ft[:3, :3] = exp_so3(np.array([0.0, np.pi / 2, 0.0]))  # ft z = tip x
    T_tip_ft[:3, 3] = [0.01, 0.0, 0.02]
    ctrl = make_controller("pd_pi")
    p = cc.CoreParams(controller=ctrl, T_tip_ft=T_tip_ft, tool_axis_tip=(1.0, 0.0, 0.0),
                      force_sign=-1.0)
    F_ft = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -3.0])  # the wall pushes back along -ft z
    assert cc.normal_force(F_ft, p) == pytest.approx(3.0, abs=1e-12)
    # coAd is the dual of Ad: power is frame independent
    V_tip = np.random.default_rng(0).normal(size=6)
    V_ft = np.linalg.solve(Ad(T_tip_ft), V_tip)
    assert float(coAd(T_tip_ft) @ F_ft @ V_tip) == pytest.approx(float(F_ft @ V_ft), abs=1e-12)


def test_geometry_reuse_between_wrenches_is_exact() -> None:
    """The force loop reuses e_s, L and J_t (and their pseudo-inverses) while the lines,
    reference, vehicle and arm state are unchanged, and L while only the state changes; every
    output must equal a step that recomputes them (the model Jacobian, lines dropping and
    coming back, a new reference), with every memo of tdacm.control.fastpath off."""
    from services.controller.service import ControllerSettings, build_core

    def run(reuse: bool) -> list[tuple[object, ...]]:
        core = build_core(ControllerSettings(model_preset="seed_probe", auto_start=True))
        n_q = core.params.system.n_q  # type: ignore[union-attr]
        rng = np.random.default_rng(3)
        T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
        s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
        ref = _reference()
        core.step(ref)
        outs: list[tuple[object, ...]] = []
        for k in range(1, 1500):
            t = k * MS
            if k % 10 == 1:
                core.step(cc.VehicleEvent(t, np.array([0.0, -0.86, 1.0]) + 1e-3 * rng.normal(size=3),
                                          _quat_z(np.pi / 2)))
                core.step(cc.ArmEvent(t, 1e-2 * rng.normal(size=n_q), np.zeros(n_q)))
            if k % 33 == 1:
                ids = (0, 2) if k % 400 < 100 else (0, 1, 2)
                core.step(cc.LinesEvent(t, ids, (s + 1e-3 * rng.normal(size=(3, 2)))[list(ids)]))
            if k == 700:
                core.step(cc.ReferenceEvent(t, ref.ids, ref.s_d, ref.s_d_dot, 0.5, 0.0))
            if not reuse:
                core.state = replace(core.state, geometry=None)
            for o in core.step(cc.WrenchEvent(t, np.array([0, 0, 0, -1 - np.sin(k / 90), 0, 0]))):
                outs.append(tuple(np.asarray(v).tobytes() if isinstance(v, np.ndarray) else v
                                  for v in vars(o).values()))
        return outs

    from tdacm.control import fastpath

    reused = run(True)
    fastpath.CACHE = False  # every memo of the laws recomputes (pseudo-inverses, sums, ...)
    try:
        fresh = run(False)
    finally:
        fastpath.CACHE = True
    assert len(reused) == len(fresh) > 3000
    assert reused == fresh


def test_geometry_halves_are_kept_apart() -> None:
    """A new vehicle/arm state recomputes J_t but keeps e_s and L (the same arrays, so the law
    keeps L^+), new lines recompute L but keep J_t; the Geometry's arrays are read-only."""
    from services.controller.service import ControllerSettings, build_core

    core = build_core(ControllerSettings(model_preset="seed_probe", plant_dynamics="full",
                                         auto_start=True))
    n_q = core.params.system.n_q  # type: ignore[union-attr]
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
    p0 = np.array([0.0, -0.86, 1.0])
    core.step(_reference())
    core.step(cc.VehicleEvent(MS, p0, _quat_z(np.pi / 2)))
    core.step(cc.ArmEvent(MS, np.zeros(n_q), np.zeros(n_q)))
    core.step(cc.LinesEvent(MS, (0, 1, 2), s))
    wrench = np.array([0, 0, 0, 0, 0, -0.5])
    for k in (1, 2):
        core.step(cc.WrenchEvent(k * MS, wrench))
    g1 = core.state.geometry
    core.step(cc.VehicleEvent(3 * MS, p0 + 1e-3, _quat_z(np.pi / 2 + 0.01)))
    core.step(cc.ArmEvent(3 * MS, 1e-2 * np.ones(n_q), np.zeros(n_q)))
    core.step(cc.WrenchEvent(3 * MS, wrench))
    g2 = core.state.geometry
    assert g1 is not None and g2 is not None and g2 is not g1
    assert g2.L is g1.L and g2.e_s is g1.e_s and g2.J_t is not g1.J_t
    core.step(cc.LinesEvent(4 * MS, (0, 1, 2), s + 1e-3))
    core.step(cc.WrenchEvent(4 * MS, wrench))
    g3 = core.state.geometry
    assert g3 is not None and g3.J_t is g2.J_t and g3.L is not g2.L
    for a in (g3.e_s, g3.L, g3.J_t, g3.s_d_dot):
        assert a is not None and not a.flags.writeable


def test_arm_strains_keep_the_bending_columns_of_J_t() -> None:
    """arm_strains=[bend_y, bend_z] (a tendon-driven rod): J_t is the virtual camera's twist
    (the paper's virtual camera) from the model's camera Jacobian (an independent call of the model)
    restricted to UAV x, y, z, yaw and the two bending columns, the law's rates map back into
    arm/cmd with torsion and extension at zero. The virtual camera has no roll or pitch rows,
    so the camera roll about the arm axis the bending cannot give (a small singular value of
    the real camera's J_t on a bent arm) is not in it, and the damped inverse does not see a
    singularity."""
    from services.controller.service import ControllerSettings, build_core
    from tdacm.errors import ConfigError

    core = build_core(ControllerSettings(model_preset="seed_probe", auto_start=True,
                                         arm_strains=["bend_y", "bend_z"],
                                         pinv_sigma_min=0.2, pinv_mu_max=0.2))
    S = core.params.system
    assert core.params.arm_coords == (1, 2)
    q = np.array([0.0, 0.5, -0.8, 0.0])
    p, quat = np.array([0.0, -0.86, 1.0]), _quat_z(np.pi / 2)
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
    core.step(_reference())
    core.step(cc.VehicleEvent(MS, p, quat))
    core.step(cc.ArmEvent(MS, q, np.zeros(4)))
    core.step(cc.LinesEvent(MS, (0, 1, 2), s))
    core.step(cc.WrenchEvent(MS, np.zeros(6)))
    outs = core.step(cc.WrenchEvent(2 * MS, np.zeros(6)))
    _, J = S.camera_jacobian(S.initial_state(p_w_uav=p, quat_w_uav=quat, q=q, hover=False))
    geo = core.state.geometry
    assert geo is not None and geo.J_t is not None
    # the UAV faces the wall level at yaw pi/2, so the virtual camera is the facing camera
    R_vc_cam = trj.R_FACING.T @ S.camera_jacobian(S.initial_state(
        p_w_uav=p, quat_w_uav=quat, q=q, hover=False))[0][:3, :3]
    cols = [0, 1, 2, 3, 5, 6]
    want = np.zeros((6, 6))
    want[1, 3] = -1.0  # yaw about world z = about the level camera's -y; no roll, no pitch
    want[3:] = R_vc_cam @ J[3:, cols]
    np.testing.assert_allclose(geo.J_t, want, atol=1e-12)
    arm = next(o for o in outs if isinstance(o, cc.ArmCmd))
    status = next(o for o in outs if isinstance(o, cc.Status))
    assert arm.values.shape == (4,) and arm.values[0] == 0.0 and arm.values[3] == 0.0
    np.testing.assert_array_equal(arm.values[1:3], status.q_dot_des[4:])
    sv = np.linalg.svd(geo.J_t[[1, 3, 4, 5]], compute_uv=False)  # the rows it has
    sv_L = np.linalg.svd(geo.L, compute_uv=False)
    assert sv[-1] > 0.2  # above the damping threshold: nothing to damp in J_t
    assert status.sigma_min == pytest.approx(min(sv[-1], sv_L[-1]), rel=1e-9)
    # the real camera's J_t had the bending's missing roll at 0.04 (docs/control.md 11)
    assert np.linalg.svd(J[:, cols], compute_uv=False)[-1] < 0.2
    with pytest.raises(ConfigError, match="unknown strains"):
        S.strain_coords(["bend_x"])
    with pytest.raises(ConfigError, match="arm_coords"):
        cc.CoreParams(controller=core.params.controller, jacobian="model", system=S,
                      arm_coords=(1, 7))
    with pytest.raises(ConfigError, match="force_limit_N"):  # checked after arm_coords too
        cc.CoreParams(controller=core.params.controller, jacobian="model", system=S,
                      arm_coords=(1, 2), force_limit_N=0.0)


@pytest.mark.parametrize("hold_s", [0.15, 0.0])
def test_frozen_features_hold_the_vision_feedback_while_the_force_loop_goes_on(
        hold_s: float) -> None:
    """The image stops at 50 ms (the lines keep their last sample) while the wrench and the
    vehicle state go on for 0.6 s, inside the 1 s lines timeout. Past vision_hold_s the core
    holds the vision feedback: with the projection variant the camera then moves along its
    optical axis only (the force channel), neither sideways nor in yaw. Without the hold
    (vision_hold_s = 0) the stale error keeps driving the camera sideways."""
    rig = _Rig((0.01, -0.0005, -0.008))
    core = _core(lines_timeout_s=1.0, vision_hold_s=hold_s)
    core.step(_reference())
    freeze, end = 50, 650  # ms
    statuses: list[cc.Status] = []
    pose: dict[int, tuple[np.ndarray, float]] = {}
    for k in range(1, end + 1):
        last = None
        for ev in rig.events(k * MS):
            if isinstance(ev, cc.LinesEvent) and k > freeze:
                continue
            for o in core.step(ev):
                if isinstance(o, cc.VehicleCmd):
                    last = o
                elif isinstance(o, cc.Status):
                    statuses.append(o)
        assert last is not None and (k == 1 or not last.hold)  # k = 1: starting
        rig.apply(last, 1e-3)
        pose[k] = (rig.T_w_cam(), rig.yaw)
    onset = freeze + round(1e3 * hold_s) + 1  # the first step with lines > hold_s old
    T0, yaw0 = pose[onset]
    T1, yaw1 = pose[end]
    moved_cam = T0[:3, :3].T @ (T1[:3, 3] - T0[:3, 3])  # in the camera frame at the onset
    lateral = float(np.linalg.norm(moved_cam[:2]))
    held = [s for s in statuses if s.vision_held]
    assert all(s.mode != "safe" for s in statuses if s.stamp_ns > MS)  # the loop stays closed
    if hold_s > 0.0:
        assert [s.stamp_ns for s in held] == [k * MS for k in range(onset, end + 1)]
        assert held[0].reason == "vision held: lines 151 ms old"
        assert lateral < 1e-9 and abs(yaw1 - yaw0) < 1e-12
        assert abs(moved_cam[2]) > 1e-6  # ... while the force channel moves along the axis
    else:
        assert held == []
        assert lateral > 1e-3  # 0.5 s on a stale error: millimetres sideways
