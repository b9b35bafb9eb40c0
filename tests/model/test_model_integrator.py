"""The linearly-implicit step: stable at 1 ms with stiff strains and contact, accurate against a
fine-step reference, consistent with statics; the UAV inner loop; the sensor models."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm import se3
from tdacm.model.params import SimParams
from tdacm.model.statics import solve_statics
from tdacm.model.system import CoupledSystem, Inputs

TIP_AGREE_MAX_M = 5e-3
"""worst tip disagreement of 1 ms vs 0.1 ms steps (m); it occurs at the impact."""
TIP_AGREE_MEAN_M = 1e-3


def _push(basis: str, dt: float, T: float = 1.2):
    S = CoupledSystem(SimParams.preset("seed").with_basis(basis))
    s = S.initial_state(p_w_uav=(0.0, -0.6, 1.0))
    u = Inputs(v_w_cmd=np.array([0.0, 0.15, 0.0]))
    tips, fn = [], []
    n_rec = round(0.1 / dt)
    for i in range(round(T / dt)):
        s = S.step(s, u, dt)
        if (i + 1) % n_rec == 0:
            o = S.observe(s)
            tips.append(o.T_w_tip[:3, 3])
            fn.append(o.f_n)
    return np.array(tips), np.array(fn), S, s


@pytest.mark.parametrize("basis", ["constant", "quadratic"])
def test_push_into_wall_at_1ms_is_stable_and_matches_fine_step(basis):
    """UAV flies the arm into the wall (k_e = 1e4 N/m, extension + torsion active)."""
    tips, fn, S, s = _push(basis, 1e-3)
    tips_f, _, _, _ = _push(basis, 1e-4)
    assert np.all(np.isfinite(tips))
    assert fn[-1] > 0.1  # in contact at the end, pushing
    err = np.linalg.norm(tips - tips_f, axis=1)
    assert err.max() < TIP_AGREE_MAX_M
    assert err.mean() < TIP_AGREE_MEAN_M
    o = S.observe(s)
    assert abs(o.f_n - S.params.wall.k_e * o.p) < 1e-9  # undamped penalty, f = k_e p


def test_arm_settles_to_the_static_solution_under_tendon_tension():
    p = SimParams.preset("seed").with_basis("quadratic")
    S = CoupledSystem(p, fixed_base=True)
    ten = np.array([0.4, 0.1, 0.0, 0.0])
    ref = solve_statics(S, tensions=ten, gravity=True, contact=False,
                        T_w_base=S.pose(S.initial_state(), "arm_base"))
    s = S.initial_state()
    u = Inputs(arm_values=ten)
    for _ in range(3000):
        s = S.step(s, u)
    assert np.abs(s.q_dot).max() < 1e-3
    tip = S.pose(s, "tip")[:3, 3]
    assert np.linalg.norm(tip - ref.T_w_tip[:3, 3]) < 1e-4


def test_displacement_mode_pulls_the_tendon():
    S = CoupledSystem(SimParams.preset("seed").updated(gravity=(0, 0, 0)), fixed_base=True)
    s = S.initial_state()
    # pull T1 (+y) by 0.2 mm, pay out its antagonist T3 (-y) by 1 mm
    u = Inputs(arm_mode="displacement", arm_values=np.array([2e-4, 0.0, -1e-3, 0.0]))
    for _ in range(1500):
        s = S.step(s, u)
    o = S.observe(s, u)
    assert o.tendon_tensions[0] > 0 and np.all(o.tendon_tensions[1:] == 0)
    stretch = 2e-4 + o.tendon_lengths[0] - S.tendon_rest_lengths[0]
    assert abs(o.tendon_tensions[0] - S.params.arm.tendon_stiffness * stretch) < 1e-9
    assert S.tendon_lengths(s.q)[0] < S.tendon_rest_lengths[0]  # the pulled side shortens


def test_inner_loop_hovers_tracks_velocity_and_yaw_rate():
    p = SimParams.preset("seed").updated(wall={"enabled": False})
    S = CoupledSystem(p)
    s = S.initial_state(p_w_uav=(0, 0, 1.0))
    for _ in range(2000):
        s = S.step(s, Inputs())
    assert abs(s.p_w_uav[2] - 1.0) < 0.02
    u = Inputs(v_w_cmd=np.array([0.4, -0.2, 0.1]), yaw_rate_cmd=0.3)
    for _ in range(4000):
        s = S.step(s, u)
    R = S.pose(s, "uav")[:3, :3]
    v_w = R @ s.eta_uav[3:]
    assert np.abs(v_w - u.v_w_cmd).max() < 0.03
    assert abs((R @ s.eta_uav[:3])[2] - 0.3) < 0.03
    tilt = np.arccos(np.clip(R[2, 2], -1, 1))
    assert tilt < p.uav.inner_loop.max_tilt
    assert p.uav.inner_loop.thrust_min <= s.thrust_torque[0] <= p.uav.inner_loop.thrust_max


def test_large_rotations_of_the_base_are_not_singular():
    """Spin the free UAV about a tilted axis through > 2 pi: the quaternion stays unit and
    the pose follows exp of the constant body twist."""
    p = SimParams.preset("seed").updated(gravity=(0.0, 0.0, 0.0), wall={"enabled": False},
                                         arm={"density": 1e-6, "tip_mass": 0.0})
    S = CoupledSystem(p, uav_control=False)
    s = S.initial_state(p_w_uav=(0, 0, 0), yaw=0.0)
    eta = np.array([0.0, 0.0, 9.0, 0.0, 0.0, 0.0])  # about the principal z axis: steady
    s = S.state_from(s, eta_uav=eta)
    g0 = S.pose(s, "uav")
    for _ in range(1000):
        s = S.step(s, Inputs())
    assert abs(np.linalg.norm(s.quat_w_uav) - 1.0) < 1e-12
    g_ref = g0 @ se3.exp_se3(eta * 1.0)
    assert np.abs(S.pose(s, "uav") - g_ref).max() < 1e-6


def test_ft_sensor_reads_the_wall_wrench_with_seeded_noise_and_bias():
    p = SimParams.preset("seed").updated(
        sensors={"ft_bias": (0.001, 0, 0, 0.05, 0, 0)}, wall={"contact_offset": (0.01, 0, 0)})
    S = CoupledSystem(p, fixed_base=True)
    s = S.initial_state(p_w_uav=(0.0, -0.55 + 1e-4 - 0.01, 1.0))
    o = S.observe(s)
    assert o.p > 0 and abs(o.f_n - p.wall.k_e * o.p) < 1e-12
    # the wall pushes the tool back along -world y; in ft (z = tip x = world y) that is -z
    f_ref = np.array([0.0, 0.0, -o.f_n])
    assert np.abs(o.F_ft[3:] - (f_ref + np.array([0.05, 0, 0]))).max() < 1e-9
    r1 = S.observe(s, rng=np.random.default_rng(7)).F_ft
    r2 = S.observe(s, rng=np.random.default_rng(7)).F_ft
    assert np.array_equal(r1, r2) and not np.array_equal(r1, o.F_ft)
    m = S.mocap(s, rng=np.random.default_rng(3))
    assert np.linalg.norm(m["tip"][:3, 3] - o.T_w_tip[:3, 3]) < 5 * np.sqrt(3) * 2e-4


def test_contact_damping_and_regularised_coulomb_friction():
    p = SimParams.preset("seed").updated(wall={"c_e": 20.0, "mu": 0.4, "v_slip": 1e-3})
    S = CoupledSystem(p)
    s = S.initial_state(p_w_uav=(0.0, -0.55 + 2e-4, 1.0))  # tip 0.2 mm into the wall
    # body x = world +y (into the wall), body y = world -x
    v_in, v_t = 0.01, 0.05
    s = S.state_from(s, eta_uav=np.array([0, 0, 0, v_in, -v_t, 0.0]))
    t = S.terms(s)
    f_n = p.wall.k_e * t.p + p.wall.c_e * v_in
    assert abs(t.f_n - f_n) < 1e-9
    f_t_ref = -p.wall.mu * f_n * v_t / np.hypot(v_t, p.wall.v_slip)
    assert abs(t.f_w[0] - f_t_ref) < 1e-9  # opposes the sliding along world +x
    assert abs(t.f_w[1] + f_n) < 1e-9 and abs(t.f_w[2]) < 1e-12
    # with friction and damping on, a sideways slide in contact stays stable at 1 ms
    u = Inputs(v_w_cmd=np.array([0.2, 0.1, 0.0]))
    for _ in range(800):
        s = S.step(s, u)
    assert np.all(np.isfinite(s.q)) and S.terms(s).f_n > 0


def test_all_six_strains_undamped_stay_stable_at_1ms_in_contact():
    """Shear (G A ~ 6e4 N) and extension active, no material damping: the implicit step with
    the contact stiffness in its matrix does not blow up (explicit RK4 would at 1 ms)."""
    p = SimParams.preset("seed").with_basis("linear")
    arm = p.arm.model_dump()
    arm["damping"] = 0.0
    arm["basis"]["strains"] = ["torsion", "bend_y", "bend_z", "extension", "shear_y", "shear_z"]
    S = CoupledSystem(p.updated(arm=arm))
    s = S.initial_state(p_w_uav=(0.0, -0.6, 1.0))
    u = Inputs(v_w_cmd=np.array([0.0, 0.15, 0.0]))
    f = []
    for i in range(1500):
        s = S.step(s, u)
        if i % 50 == 0:
            f.append(S.observe(s).f_n)
    assert np.all(np.isfinite(s.q)) and max(f) > 0.1
    assert max(f) < 50.0  # bounded impact, no numerical blow-up


def test_backbone_nodes_are_kept_out_of_the_wall():
    """A wall across the middle of the arm pushes the backbone nodes, not only the tip."""
    p = SimParams.preset("seed").updated(wall={"point": (0.0, -0.3, 0.0)}, gravity=(0, 0, 0))
    S = CoupledSystem(p, fixed_base=True)
    s = S.initial_state(p_w_uav=(0.0, -0.75, 1.0))  # base at y = -0.6, tip at y = -0.2
    t = S.terms(s)
    assert t.U_contact > 0.0 and np.abs(t.F[6:]).max() > 0.0
    off = CoupledSystem(p.updated(wall={"backbone_contact": False}), fixed_base=True)
    t_off = off.terms(s)
    assert t_off.p == t.p and t_off.f_n == t.f_n  # same tip reading
    assert t.U_contact > t_off.U_contact


def test_observe_agrees_with_the_dynamics_terms():
    p = SimParams.preset("seed").updated(wall={"c_e": 3.0, "mu": 0.2})
    S = CoupledSystem(p)
    s = S.initial_state(p_w_uav=(0.0, -0.55 + 3e-4, 1.0))
    s = S.state_from(s, eta_uav=np.array([0.1, 0, 0.2, 0.02, 0.03, 0.0]),
                     q=np.array([0.0, 0.3, -0.2, 0.0]), q_dot=np.array([0.0, 0.1, 0.2, 0.0]))
    for u in (Inputs(arm_values=np.array([0.2, -1.0, 0.0, 0.1])),
              Inputs(arm_mode="displacement", arm_values=np.array([1e-4, 0, -1e-4, 0]))):
        t, o = S.terms(s, u), S.observe(s, u)
        assert o.p == t.p and abs(o.f_n - t.f_n) < 1e-12
        assert np.allclose(o.tendon_tensions, t.tensions, atol=1e-12, rtol=0)
        assert np.allclose(o.tendon_lengths, t.tendon_lengths, atol=1e-15, rtol=0)
        assert np.allclose(o.T_w_tip, t.g[-1], atol=1e-15, rtol=0)
