"""The kinematic plant against independent computations: the camera motion over a short step
against the model's camera Jacobian J_t (finite differences of the forward kinematics), the
contact force against k_e times the penetration, the lag against its closed form."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm.errors import ConfigError
from tdacm.kinematic import KinematicParams, KinematicPlant
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem
from tdacm.se3 import log_se3


@pytest.fixture(scope="module")
def system() -> CoupledSystem:
    return CoupledSystem(SimParams.preset("seed_probe"))


def test_camera_motion_is_J_t_times_the_commanded_rates(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    rng = np.random.default_rng(3)
    q0 = rng.normal(0.0, 0.3, system.n_q)
    ps = plant.initial(p_w_uav=(0.1, -1.2, 1.0), yaw=1.3, q=q0)
    u = rng.normal(0.0, 0.5, 4 + system.n_q)  # [v_x, v_y, v_z (world), yaw rate, q_dot]
    T0, J_t = system.camera_jacobian(ps.model)
    h = 1e-6
    ps1 = plant.step(plant.command(ps, "strain_rate", u[4:], h), u[:3], float(u[3]), h)
    T1 = system.observe(ps1.model).T_w_cam
    V_fd = log_se3(np.linalg.solve(T0, T1)) / h  # body twist [w; v] of the camera
    np.testing.assert_allclose(V_fd, J_t @ u, atol=1e-5 * np.linalg.norm(J_t @ u))


def test_strains_and_uav_follow_the_commands_exactly(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    qd = np.array([0.0, 0.4, -0.2, 0.0])
    for _ in range(500):
        ps = plant.step(plant.command(ps, "strain_rate", qd, 1e-3), np.array([0.1, 0.0, -0.05]),
                        0.2, 1e-3)
    np.testing.assert_allclose(ps.model.q, 0.5 * qd, atol=1e-12)
    np.testing.assert_allclose(ps.model.p_w_uav, [0.05, -1.2, 0.975], atol=1e-12)
    ps = plant.step(plant.command(ps, "hold", np.zeros(0), 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_allclose(ps.model.q, 0.5 * qd, atol=1e-12)  # HOLD keeps the strains
    assert ps.model.t_ns == 501_000_000


def test_contact_force_is_k_e_times_the_penetration(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    k_e = system.params.wall.k_e
    ps = plant.initial(p_w_uav=(0.0, -0.95, 1.0))
    gap = -system.observe(ps.model).p  # m from the probe to the wall (y = 0)
    assert gap > 0.0
    push = gap + 2.5e-4  # 0.25 mm in
    ps = plant.step(ps, np.array([0.0, push / 1e-3, 0.0]), 0.0, 1e-3)
    ps = plant.step(ps, np.zeros(3), 0.0, 1e-3)  # at rest: no damping term
    obs = system.observe(ps.model)
    assert obs.p == pytest.approx(2.5e-4, abs=1e-9)
    assert obs.f_n == pytest.approx(k_e * 2.5e-4, rel=1e-6)
    assert np.linalg.norm(obs.F_ft[3:] - np.asarray(system.params.sensors.ft_bias)[3:]) == \
        pytest.approx(obs.f_n, rel=1e-6)
    # the sim's 1 kHz F/T path reads the same wrench without the other sensors
    moving = plant.step(ps, np.array([0.0, 0.01, 0.0]), 0.3, 1e-3)  # with the damping term
    for s in (ps, moving):
        assert np.array_equal(system.ft_wrench(s.model), system.observe(s.model).F_ft)


def test_first_order_lag(system: CoupledSystem) -> None:
    tau, dt = 0.05, 1e-4
    plant = KinematicPlant(system, params=KinematicParams(uav_tau_s=tau, arm_tau_s=tau))
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    ps = plant.command(ps, "strain_rate", np.array([0.0, 1.0, 0.0, 0.0]), 0.1)  # q_ref step
    for _ in range(round(tau / dt)):  # one time constant
        ps = plant.step(ps, np.array([0.2, 0.0, 0.0]), 0.0, dt)
    one_tau = 1.0 - np.exp(-1.0)
    assert np.linalg.norm(ps.model.eta_uav[3:]) == pytest.approx(0.2 * one_tau, rel=2e-3)
    assert ps.model.q[1] == pytest.approx(0.1 * one_tau, rel=2e-3)


def _coord(system: CoupledSystem, name: str) -> int:
    return next(i for i, s in enumerate(system.labels) if s.startswith(name))


def test_tendon_displacements_give_the_strains_of_those_paths(system: CoupledSystem) -> None:
    """The pulls of a known bent arm (from the forward tendon model) bring the plant to it, at
    the preload; torsion (no tendon length sees it) and extension (an axially stiff rod) are
    left alone."""
    plant = KinematicPlant(system)
    q_star = np.zeros(system.n_q)
    q_star[_coord(system, "bend_y")], q_star[_coord(system, "bend_z")] = 0.8, -0.5
    d = plant.drive
    pull = plant.l0 - system.tendon_lengths(q_star) + d.preload / d.tendon_stiffness
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    ps = plant.step(plant.command(ps, "displacement", pull, 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_allclose(ps.model.q, q_star, atol=1e-9)
    np.testing.assert_allclose(ps.drive.tension, d.preload, atol=1e-6)
    np.testing.assert_allclose(ps.drive.pull, pull, atol=1e-12)


def test_what_the_bending_leaves_is_tendon_stretch(system: CoupledSystem) -> None:
    """Pulls no bending fits (all four wound 1 mm more, one pair unequal): the strains are the
    least-squares fit (the residual of the path lengths is orthogonal to the bending columns of
    G = dl/dq), extension and torsion stay, and each tension is k_t times the stretch against
    the fitted path (T = k_t (pull - (l0 - l(q))), zero when slack)."""
    plant = KinematicPlant(system)
    d = plant.drive
    q_star = np.zeros(system.n_q)
    q_star[_coord(system, "bend_y")] = 0.6
    base = plant.l0 - system.tendon_lengths(q_star) + d.preload / d.tendon_stiffness
    extra = np.array([1e-3, 1.4e-3, 1e-3, 0.6e-3])
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    ps = plant.step(plant.command(ps, "displacement", base + extra, 1e-3), np.zeros(3), 0.0,
                    1e-3)
    q = np.asarray(ps.model.q)
    assert q[_coord(system, "extension")] == 0.0 and q[_coord(system, "torsion")] == 0.0
    bend = [_coord(system, "bend_y"), _coord(system, "bend_z")]
    residual = (plant.l0 - (base + extra) + d.preload / d.tendon_stiffness
                - system.tendon_lengths(q))
    G = np.asarray(system.tendon_jacobian(q))[:, bend]
    np.testing.assert_allclose(G.T @ residual, 0.0, atol=1e-12)
    expected = d.tendon_stiffness * ((base + extra) - (plant.l0 - system.tendon_lengths(q)))
    np.testing.assert_allclose(ps.drive.tension, expected, rtol=1e-9)
    assert np.all(ps.drive.tension > d.preload + 0.5 * d.tendon_stiffness * 0.6e-3)
    # paying every tendon out 1 mm past its slack length leaves them all at zero tension
    slack = base - d.preload / d.tendon_stiffness - 1e-3
    ps = plant.step(plant.command(ps, "displacement", slack, 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_array_equal(ps.drive.tension, 0.0)
    np.testing.assert_allclose(ps.model.q, q_star, atol=1e-9)


def test_hold_keeps_the_spools_and_their_tension(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    d = plant.drive
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    np.testing.assert_allclose(ps.drive.tension, d.preload)
    ps = plant.step(plant.command(ps, "hold", np.zeros(0), 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_allclose(ps.drive.tension, d.preload, atol=1e-9)  # at rest: the preload
    wound = np.asarray(ps.drive.pull) + 2e-3
    ps = plant.step(plant.command(ps, "displacement", wound, 1e-3), np.zeros(3), 0.0, 1e-3)
    for _ in range(3):
        ps = plant.step(plant.command(ps, "hold", np.zeros(0), 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_allclose(ps.drive.pull, wound, atol=1e-12)
    np.testing.assert_allclose(ps.drive.tension, d.preload + d.tendon_stiffness * 2e-3, rtol=1e-6)


def test_tension_commands_need_the_dynamics(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    ps = plant.initial()
    with pytest.raises(ConfigError, match="kinematic plant"):
        plant.command(ps, "tension", np.zeros(4), 1e-3)
    with pytest.raises(ConfigError):
        KinematicParams(uav_tau_s=-1.0)
