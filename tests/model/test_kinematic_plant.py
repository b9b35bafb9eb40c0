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


def test_tendon_displacements_give_the_strains_of_those_paths(system: CoupledSystem) -> None:
    """The pulls of a known bent arm (from the forward tendon model) bring the plant to it;
    torsion, which no tendon length sees, is left alone."""
    plant = KinematicPlant(system)
    labels = system.labels
    q_star = np.zeros(system.n_q)
    for name, v in (("bend_y", 0.8), ("bend_z", -0.5), ("extension", -0.002)):
        q_star[next(i for i, s in enumerate(labels) if s.startswith(name))] = v
    d = plant.drive
    pull = plant.l0 - system.tendon_lengths(q_star) + d.preload / d.tendon_stiffness
    ps = plant.initial(p_w_uav=(0.0, -1.2, 1.0))
    ps = plant.step(plant.command(ps, "displacement", pull, 1e-3), np.zeros(3), 0.0, 1e-3)
    np.testing.assert_allclose(ps.model.q, q_star, atol=1e-9)
    np.testing.assert_allclose(system.tendon_lengths(ps.model.q),
                               system.tendon_lengths(q_star), atol=1e-12)


def test_tension_commands_need_the_dynamics(system: CoupledSystem) -> None:
    plant = KinematicPlant(system)
    ps = plant.initial()
    with pytest.raises(ConfigError, match="kinematic plant"):
        plant.command(ps, "tension", np.zeros(4), 1e-3)
    with pytest.raises(ConfigError):
        KinematicParams(uav_tau_s=-1.0)
