"""Tendon drive: the tension law, motor limits, and the arm responding the way the hardware does."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm import actuators as ac
from tdacm.devices.odrive import (
    AxisCommand,
    AxisError,
    AxisSim,
    ControlMode,
    TendonParams,
    axis_step,
    motor_from_tendon,
)
from tdacm.errors import ShapeError
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem

DT = 1e-3
PULL_TOL = 5e-5
"""m: a position-controlled spool settles on its setpoint to this (integral action)."""
TENSION_TOL = 0.02
"""N: torque-mode tension at rest versus tau / r, beyond the motor's stiction band."""


@pytest.fixture(scope="module")
def plant() -> ac.ActuatedPlant:
    return ac.ActuatedPlant(CoupledSystem(SimParams(), fixed_base=True))


def _run(plant: ac.ActuatedPlant, ps: ac.PlantState, mode: str, values, n: int
         ) -> ac.PlantState:
    for _ in range(n):
        ps = plant.command(ps, mode, np.asarray(values, float), DT)
        ps = plant.step(ps, np.zeros(3), 0.0, DT)
    return ps


def test_tension_law_by_hand() -> None:
    p = ac.TendonDriveParams(tendon_stiffness=1000.0, tendon_damping=2.0)
    l0 = np.full(4, 0.4)
    l_q = np.array([0.399, 0.4, 0.401, 0.4])
    pull = np.array([0.002, 0.0005, 0.0005, -0.001])
    T, e = ac.tendon_tension(pull, np.array([0.01, 0, 0, 0]), l_q, np.zeros(4), l0, p)
    # e = pull - (l0 - l_q): path shortened by 1 mm on tendon 1, lengthened by 1 mm on tendon 3
    np.testing.assert_allclose(e, [0.001, 0.0005, 0.0015, -0.001], atol=1e-15)
    np.testing.assert_allclose(T, [1000 * 0.001 + 2 * 0.01, 0.5, 1.5, 0.0], atol=1e-12)


def test_initial_drive_is_taut_at_preload(plant: ac.ActuatedPlant) -> None:
    ps = plant.initial()
    ps = plant.step(ps, np.zeros(3), 0.0, DT)
    np.testing.assert_allclose(ps.drive.tension, plant.drive.preload, rtol=1e-6)


def test_pulling_the_plus_y_tendon_bends_toward_plus_y(plant: ac.ActuatedPlant) -> None:
    ps = plant.initial()
    sp = np.full(4, plant.drive.preload / plant.drive.tendon_stiffness)
    sp[0] += 0.004  # tendon 1 sits at +y of the cross-section (ArmParams.tendon_angles)
    sp[2] -= 0.004
    ps = _run(plant, ps, "displacement", sp, 1500)
    np.testing.assert_allclose(ps.drive.pull, sp, atol=PULL_TOL)
    T_w_base = plant.system.pose(ps.model, "arm_base")
    T_w_tip = plant.system.pose(ps.model, "tip")
    tip_b = np.linalg.solve(T_w_base, np.r_[T_w_tip[:3, 3], 1.0])[:3]
    assert tip_b[1] > 0.02  # tip moved toward the pulled tendon's side (+y of the base)
    assert ps.drive.errors == 0
    # tendons hold what the motors are loaded with: T = k_t e at rest
    np.testing.assert_allclose(ps.drive.tension,
                               plant.drive.tendon_stiffness * np.maximum(ps.drive.elongation, 0),
                               atol=0.05)


def test_strain_rate_mode_integrates_and_the_arm_follows(plant: ac.ActuatedPlant) -> None:
    ps = plant.initial()
    labels = plant.system.labels
    i = next(k for k, s in enumerate(labels) if s.startswith("bend_z"))
    qd = np.zeros(plant.system.n_q)
    qd[i] = 1.0  # 1/m/s for 0.5 s
    ps = _run(plant, ps, "strain_rate", qd, 500)
    assert ps.drive.q_ref[i] == pytest.approx(0.5, abs=1e-9)
    ps = _run(plant, ps, "hold", [], 800)
    assert ps.model.q[i] == pytest.approx(0.5, rel=0.25)
    assert np.all(ps.drive.tension >= 0.0)


def test_torque_mode_and_the_torque_limit(plant: ac.ActuatedPlant) -> None:
    ps = plant.initial()
    T_cmd = np.array([2.0, 1.0, 1.0, 1.0])
    ps = _run(plant, ps, "tension", T_cmd, 1500)
    # at rest the spool holds tau / r up to its stiction band (Coulomb friction / r)
    band = getattr(plant.drive.axis, "coulomb_friction", 0.0) / plant.drive.spool_radius
    assert np.all(np.abs(ps.drive.tension - T_cmd) <= band + TENSION_TOL)
    # asking for more than the motor can hold saturates at tau_max / r
    assert ac.command(ps.drive, plant.drive, "tension", np.full(4, 1e3), DT,
                      plant.system.tendon_lengths, plant.l0).setpoint.max() == pytest.approx(
        plant.drive.tension_max)


def test_bad_commands_raise(plant: ac.ActuatedPlant) -> None:
    ps = plant.initial()
    with pytest.raises(ac.ShapeError):
        plant.command(ps, "displacement", np.zeros(3), DT)
    with pytest.raises(ac.ConfigError):
        plant.command(ps, "wiggle", np.zeros(4), DT)  # type: ignore[arg-type]
    with pytest.raises(ac.ConfigError):
        ac.TendonDriveParams(spool_radius=0.0)


def _composed_step(pl: ac.ActuatedPlant, ps: ac.PlantState, v: np.ndarray, yaw_rate: float,
                   dt: float) -> ac.PlantState:
    """The plant step composed from its documented pieces (module doc of tdacm.actuators):
    tensions from motors and arm, ``CoupledSystem.step`` under ``Inputs(..., 'tension', T)``,
    the motors under T, the new path lengths and their backward difference."""
    from tdacm.model.system import Inputs

    d = ps.drive
    T, e = ac.tendon_tension(d.pull, d.pull_rate, ps.l_q, ps.l_q_dot, pl.l0, pl.drive)
    s = pl.system.step(ps.model, Inputs(v_w_cmd=v, yaw_rate_cmd=yaw_rate, arm_mode="tension",
                                        arm_values=T), dt)
    d = ac.with_tension(ac.drive_step(d, pl.drive, T, dt), T, e)
    l_q = pl.system.tendon_lengths(s.q)
    return ac.PlantState(s, d, l_q, (l_q - ps.l_q) / dt, ps.step + 1)


@pytest.mark.parametrize("basis", ["constant", "quadratic"])
def test_fast_step_is_the_composed_step_bit_for_bit(basis: str) -> None:
    """ActuatedPlant.step skips the Inputs conversion (CoupledSystem.step_tension) for speed:
    over a push into the wall with strain-rate, hold and tension commands it must give exactly
    the composed step's states."""
    p = SimParams.preset("seed").with_basis(basis)  # contact at the tip, 0.05 mm in
    pl = ac.ActuatedPlant(CoupledSystem(p))
    fast = slow = pl.initial(p_w_uav=(0.0, -0.55 + 5e-5, 1.0), yaw=np.pi / 2)
    rng = np.random.default_rng(3)
    v, dt = np.array([0.02, 0.01, 0.0]), 1e-3
    f_max = 0.0
    for k in range(300):
        mode = ("strain_rate", "hold", "tension")[(k // 100) % 3]
        vals = (rng.normal(0.0, 0.5, pl.system.n_q) if mode == "strain_rate"
                else np.zeros(0) if mode == "hold" else np.full(4, 1.5))
        fast = pl.step(pl.command(fast, mode, vals, dt), v, 0.1, dt)
        slow = _composed_step(pl, pl.command(slow, mode, vals, dt), v, 0.1, dt)
        for name in ("p_w_uav", "quat_w_uav", "eta_uav", "q", "q_dot", "thrust_torque"):
            assert np.array_equal(getattr(fast.model, name), getattr(slow.model, name)), (k, name)
        for name in ("pull", "tension", "elongation", "setpoint", "q_ref"):
            assert np.array_equal(getattr(fast.drive, name), getattr(slow.drive, name)), (k, name)
        assert np.array_equal(fast.l_q, slow.l_q) and np.array_equal(fast.l_q_dot, slow.l_q_dot)
        f_max = max(f_max, pl.system.observe(fast.model).f_n)
    assert f_max > 0.1  # the run pushed on the wall


def test_step_tension_refuses_bad_shapes() -> None:
    S = CoupledSystem(SimParams.preset("seed"))
    s = S.initial_state()
    with pytest.raises(ShapeError, match="tension"):
        S.step_tension(s, np.zeros(3), 0.0, np.zeros(3), 1e-3)
    with pytest.raises(ShapeError, match="dt"):
        S.step_tension(s, np.zeros(3), 0.0, np.zeros(4), 0.0)


def _axis_loop(st: ac.TendonDriveState, p: ac.TendonDriveParams, tension: np.ndarray,
               dt: float) -> tuple[AxisSim, ...]:
    """The drive's motors one by one through the ODrive axis model (tdacm.devices.odrive):
    position control on the setpoint's motor angle, or torque control in tension mode."""
    tp = TendonParams(spool_radius=p.spool_radius, stiffness=p.tendon_stiffness,
                      damping=p.tendon_damping, pretension=0.0)
    out = []
    for a, sp, ten in zip(st.axes, st.setpoint.tolist(), tension.tolist(), strict=True):
        if st.mode == "tension":
            cmd = AxisCommand(control_mode=ControlMode.TORQUE_CONTROL,
                              input_torque=sp * p.spool_radius)
        else:
            cmd = AxisCommand(control_mode=ControlMode.POSITION_CONTROL,
                              input_pos=motor_from_tendon(sp, p.spool_radius))
        out.append(axis_step(a, cmd, True, p.axis, tp, dt, external_tension=ten))
    return tuple(out)


@pytest.mark.parametrize("mode", ["strain_rate", "displacement", "hold", "tension"])
def test_drive_step_is_the_odrive_axis_model_bit_for_bit(mode: str) -> None:
    """drive_step steps the axes at once: the same states as axis_step per axis, over random
    states that saturate the torque, hit the velocity limit and the position limits, hold a
    latched error, and see slack (zero or negative) tensions."""
    rng = np.random.default_rng(7)
    p = ac.TendonDriveParams()
    n = p.n_tendons
    hit = {"saturated": 0, "limit_error": 0, "stuck": 0}
    for k in range(400):
        axes = tuple(AxisSim(pos=float(rng.normal(0.0, 1.2)), vel=float(rng.normal(0.0, 6.0)),
                             vel_integrator=float(rng.normal(0.0, 0.5)),
                             error=AxisError.NONE if rng.random() > 0.15
                             else AxisError.POSITION_LIMIT_VIOLATION)
                     for _ in range(n))
        sp = rng.normal(0.0, 0.02, n) if mode != "tension" else rng.uniform(-1.0, 60.0, n)
        if k % 7 == 0:  # a rotor at rest on its setpoint, nearly unloaded: friction holds it
            sp = sp if mode != "tension" else np.full(n, 0.05)
            axes = tuple(AxisSim(pos=motor_from_tendon(x, p.spool_radius)) for x in sp)
        st = replace(ac.initial_drive(p, 2), axes=axes, mode=mode, setpoint=sp)
        ten = rng.normal(5.0, 8.0, n) if k % 7 else np.full(n, 1e-3)
        dt = (1e-3, 2e-3, 5e-4)[k % 3]
        want = _axis_loop(st, p, ten, dt)
        got = ac.drive_step(st, p, ten, dt).axes
        assert got == want, k
        hit["saturated"] += sum(abs(a.torque_target) == p.axis.torque_limit for a in got)
        hit["limit_error"] += sum(a.error != AxisError.NONE for a in got)
        hit["stuck"] += sum(a.vel == 0.0 for a in got)
    assert all(v > 20 for v in hit.values()), hit  # every branch was taken
    with pytest.raises(ac.ConfigError):
        ac.drive_step(st, p, ten, 0.0)
