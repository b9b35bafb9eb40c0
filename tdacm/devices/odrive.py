"""ODrive axis model, CAN Simple enumerations and classical-CAN bus load (pure functions).

The byte layouts live in the CAN Simple DBC (``odrive-cansimple-0.6.10.dbc``, shipped in the
``odrive-can`` package) and are encoded by ``cantools`` in the services; this module holds what
the DBC does not: the enumerations as Python types (checked against the DBC's value tables in
the tests), the length of a CAN frame on the wire, spool kinematics and an ODrive-like cascaded
position/velocity/torque loop driving a spool that winds a tendon.

Sign convention (matches ``tdacm.v1.ArmState``): a positive motor position winds the tendon on
the spool, i.e. *pulls* it; tendon displacement ``delta_l`` (m) is positive when pulled.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from enum import IntEnum, IntFlag

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError

TWO_PI = 2.0 * math.pi


class AxisState(IntEnum):
    """``Axis_State`` / ``Axis_Requested_State`` (ODrive 0.6 ``AxisState``)."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    SENSORLESS_CONTROL = 5
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8


class ControlMode(IntEnum):
    """``Control_Mode`` of Set_Controller_Mode (0x00B)."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """``Input_Mode`` of Set_Controller_Mode (0x00B); the emulator implements PASSTHROUGH."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class ProcedureResult(IntEnum):
    """``Procedure_Result`` of the heartbeat (0x001): how the last requested state ended."""

    SUCCESS = 0
    BUSY = 1
    CANCELLED = 2
    DISARMED = 3
    NO_RESPONSE = 4
    POLE_PAIR_CPR_MISMATCH = 5
    PHASE_RESISTANCE_OUT_OF_RANGE = 6
    PHASE_INDUCTANCE_OUT_OF_RANGE = 7
    UNBALANCED_PHASES = 8
    INVALID_MOTOR_TYPE = 9
    ILLEGAL_HALL_STATE = 10
    TIMEOUT = 11
    HOMING_WITHOUT_ENDSTOP = 12
    INVALID_STATE = 13
    NOT_CALIBRATED = 14
    NOT_CONVERGING = 15


def procedure_result_name(code: int) -> str:
    """Name of a ``Procedure_Result`` code, ``UNKNOWN(<code>)`` for one the DBC does not list."""
    try:
        return ProcedureResult(code).name
    except ValueError:
        return f"UNKNOWN({code})"


def enable_backoff_s(failures: int, base_s: float = 0.5, max_s: float = 8.0) -> float:
    """Wait (s) before the next closed-loop request after ``failures`` failed ones: doubling
    from ``base_s``, capped at ``max_s``."""
    if failures < 0:
        raise ConfigError(f"expected failures >= 0, got {failures}")
    return float(min(max_s, base_s * 2.0 ** failures))


class AxisError(IntFlag):
    """``Axis_Error`` bits of the heartbeat (0x001) and ``Active_Errors`` of Get_Error (0x003)."""

    NONE = 0
    INITIALIZING = 0x1
    SYSTEM_LEVEL = 0x2
    TIMING_ERROR = 0x4
    MISSING_ESTIMATE = 0x8
    BAD_CONFIG = 0x10
    DRV_FAULT = 0x20
    MISSING_INPUT = 0x40
    DC_BUS_OVER_VOLTAGE = 0x100
    DC_BUS_UNDER_VOLTAGE = 0x200
    DC_BUS_OVER_CURRENT = 0x400
    DC_BUS_OVER_REGEN_CURRENT = 0x800
    CURRENT_LIMIT_VIOLATION = 0x1000
    MOTOR_OVER_TEMP = 0x2000
    INVERTER_OVER_TEMP = 0x4000
    VELOCITY_LIMIT_VIOLATION = 0x8000
    POSITION_LIMIT_VIOLATION = 0x10000
    WATCHDOG_TIMER_EXPIRED = 0x1000000
    ESTOP_REQUESTED = 0x2000000
    SPINOUT_DETECTED = 0x4000000
    BRAKE_RESISTOR_DISARMED = 0x8000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


def arbitration_id(node_id: int, cmd_id: int) -> int:
    """CAN Simple 11-bit identifier ``node_id << 5 | cmd_id`` (ODrive docs, "CAN Protocol").

    >>> hex(arbitration_id(3, 0x00C))
    '0x6c'
    """
    if not 0 <= node_id < 64:
        raise ConfigError(f"expected a CAN Simple node id in 0..63, got {node_id}")
    if not 0 <= cmd_id < 32:
        raise ConfigError(f"expected a CAN Simple command id in 0..31, got {cmd_id}")
    return (node_id << 5) | cmd_id


def split_arbitration_id(can_id: int) -> tuple[int, int]:
    """Inverse of :func:`arbitration_id`: ``(node_id, cmd_id)`` of an 11-bit identifier."""
    if not 0 <= can_id <= 0x7FF:
        raise ConfigError(f"expected an 11-bit CAN identifier, got {can_id:#x}")
    return can_id >> 5, can_id & 0x1F


# --------------------------------------------------------------------------------------------
# Classical CAN frame length and bus load (ISO 11898-1; worst-case stuffing as in
# Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability analysis", 2007).
# --------------------------------------------------------------------------------------------

_TAIL_BITS = 1 + 2 + 7 + 3  # CRC delimiter, ACK slot + delimiter, end of frame, interframe space


def can_frame_bits(dlc: int, *, extended: bool = False, worst_case_stuffing: bool = True) -> int:
    """Bits a classical CAN data frame occupies on the bus, interframe space included.

    The stuffed part runs from start-of-frame to the end of the CRC: 34 + 8*dlc bits for an
    11-bit identifier, 54 + 8*dlc for a 29-bit one; the worst case adds ``(n - 1) // 4``
    stuff bits. An 8-byte standard frame is 135 bits, an extended one 160 (Davis et al. 2007).
    """
    if not 0 <= dlc <= 8:
        raise ConfigError(f"expected a classical CAN dlc in 0..8, got {dlc}")
    stuffed = (54 if extended else 34) + 8 * dlc
    stuff = (stuffed - 1) // 4 if worst_case_stuffing else 0
    return stuffed + stuff + _TAIL_BITS


@dataclass(frozen=True)
class PeriodicFrame:
    """One periodic CAN frame of a schedule: ``dlc`` bytes at ``rate_hz``."""

    name: str
    dlc: int
    rate_hz: float
    extended: bool = False


def bus_load(frames: Iterable[PeriodicFrame], bitrate_bps: float = 1e6) -> float:
    """Fraction of the bus time the schedule occupies (worst-case stuffing); > 1 cannot fit."""
    if bitrate_bps <= 0:
        raise ConfigError(f"expected a positive bitrate, got {bitrate_bps}")
    bits_per_s = 0.0
    for f in frames:
        if f.rate_hz < 0:
            raise ConfigError(f"expected a rate >= 0 Hz for {f.name}, got {f.rate_hz}")
        bits_per_s += f.rate_hz * can_frame_bits(f.dlc, extended=f.extended)
    return bits_per_s / bitrate_bps


def odrive_schedule(
    n_motors: int,
    *,
    command_rate_hz: float,
    encoder_rate_hz: float,
    heartbeat_rate_hz: float = 10.0,
    iq_rate_hz: float = 0.0,
    torques_rate_hz: float = 0.0,
    error_rate_hz: float = 0.0,
) -> list[PeriodicFrame]:
    """The periodic frames of ``n_motors`` ODrive axes on one bus, each with one setpoint
    stream (0x00C/0x00D/0x00E, 8 bytes) and its cyclic replies (0x001, 0x009, 0x014, 0x01C,
    0x003; 8 bytes each)."""
    per_motor = [
        PeriodicFrame("setpoint", 8, command_rate_hz),
        PeriodicFrame("heartbeat", 8, heartbeat_rate_hz),
        PeriodicFrame("encoder_estimates", 8, encoder_rate_hz),
        PeriodicFrame("iq", 8, iq_rate_hz),
        PeriodicFrame("torques", 8, torques_rate_hz),
        PeriodicFrame("error", 8, error_rate_hz),
    ]
    return [replace(f, name=f"{f.name}[{i}]") for i in range(n_motors) for f in per_motor]


# --------------------------------------------------------------------------------------------
# Spool kinematics
# --------------------------------------------------------------------------------------------


def tendon_from_motor(pos_rev: float, spool_radius_m: float) -> float:
    """Tendon displacement (m, pull > 0) wound by a spool of radius r at ``pos_rev`` turns:
    ``delta_l = 2 pi r pos`` (no gear; a gear ratio belongs in the spool radius)."""
    return TWO_PI * spool_radius_m * pos_rev


def motor_from_tendon(delta_l_m: float, spool_radius_m: float) -> float:
    """Motor turns (rev) for a tendon displacement (m, pull > 0); inverse of
    :func:`tendon_from_motor`."""
    if spool_radius_m <= 0:
        raise ConfigError(f"expected a spool radius > 0 m, got {spool_radius_m}")
    return delta_l_m / (TWO_PI * spool_radius_m)


def tension_from_torque(torque_nm: float, spool_radius_m: float) -> float:
    """Quasi-static tendon tension (N) held by a motor torque (N m) on the spool: ``T = tau / r``
    (the motor pulls with positive torque)."""
    if spool_radius_m <= 0:
        raise ConfigError(f"expected a spool radius > 0 m, got {spool_radius_m}")
    return torque_nm / spool_radius_m


# --------------------------------------------------------------------------------------------
# ODrive-like axis driving a spool + tendon
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AxisParams:
    """ODrive-like controller and rotor. Units as in the ODrive API (rev, rev/s, N m).

    ``pos_gain`` (rev/s)/rev, ``vel_gain`` N m/(rev/s), ``vel_integrator_gain`` N m/rev;
    ``inertia`` kg m^2 of rotor + spool; ``torque_limit`` N m; ``pos_min``/``pos_max`` rev are
    the soft travel limits (setpoints are clamped to them, overtravel by ``pos_margin`` is a
    POSITION_LIMIT_VIOLATION); ``torque_constant`` N m/A converts torque to Iq.
    """

    pos_gain: float = 20.0
    vel_gain: float = 0.05
    vel_integrator_gain: float = 0.2
    vel_limit: float = 10.0
    torque_limit: float = 1.0
    torque_constant: float = 0.083
    inertia: float = 1e-4
    viscous_friction: float = 1e-3  # N m/(rev/s)
    coulomb_friction: float = 0.002  # N m (gearbox/bearing; holds an idle spool below it)
    pos_min: float = -2.0
    pos_max: float = 2.0
    pos_margin: float = 0.25


@dataclass(frozen=True)
class TendonParams:
    """Spool and tendon load, a spring that cannot push (see :func:`tendon_tension`).

    ``spool_radius`` m; ``stiffness`` N/m and ``damping`` N s/m of tendon + arm as one spring;
    ``pretension`` N at tendon displacement ``slack`` (m, pull > 0): the spool winds ``slack``
    of loose cable from motor position 0 before the spring's pretension point. The tendon is
    taut past its knee at ``delta_l = slack - pretension / stiffness``, slack before it.
    """

    spool_radius: float = 0.01
    stiffness: float = 500.0
    damping: float = 5.0
    pretension: float = 2.0
    slack: float = 0.0


@dataclass(frozen=True)
class AxisCommand:
    """What the CAN Simple setpoint messages set (ODrive ``controller.input_*``)."""

    control_mode: ControlMode = ControlMode.POSITION_CONTROL
    input_pos: float = 0.0  # rev
    input_vel: float = 0.0  # rev/s (feed-forward in position control)
    input_torque: float = 0.0  # N m (feed-forward in position and velocity control)


@dataclass(frozen=True)
class AxisSim:
    """State of one simulated axis; ``torque_target``/``torque_estimate`` N m as in Get_Torques."""

    pos: float = 0.0  # rev
    vel: float = 0.0  # rev/s
    vel_integrator: float = 0.0  # N m
    torque_target: float = 0.0
    torque_estimate: float = 0.0
    error: AxisError = AxisError.NONE


def tendon_tension(pos_rev: float, vel_rev_s: float, tendon: TendonParams) -> float:
    """Tension (N) of the tendon at the motor state (see :class:`TendonParams`)::

        stretch = delta_l - slack + pretension / k                     (m)
        T = 0                              if stretch <= 0   (slack: a cable cannot push,
        T = max(0, k stretch + c dl_dot)   otherwise          nor damp while it hangs loose)

    so tension against pull has a slack-to-taut knee at ``stretch = 0`` (what ``tdacm
    calibrate tendons`` finds), with ``delta_l = 2 pi r pos``, ``dl_dot = 2 pi r vel``."""
    dl = tendon_from_motor(pos_rev, tendon.spool_radius) - tendon.slack
    elastic = tendon.pretension + tendon.stiffness * dl
    if elastic <= 0.0:
        return 0.0
    dl_dot = tendon_from_motor(vel_rev_s, tendon.spool_radius)
    return max(0.0, elastic + tendon.damping * dl_dot)


def axis_torque_command(
    sim: AxisSim, cmd: AxisCommand, p: AxisParams, dt: float
) -> tuple[float, float]:
    """ODrive cascade (controller.cpp): position P -> velocity PI -> torque, with the velocity
    and torque limits; returns ``(torque_setpoint N m, new velocity integrator N m)``."""
    vel_des = cmd.input_vel
    if cmd.control_mode == ControlMode.POSITION_CONTROL:
        pos_sp = min(max(cmd.input_pos, p.pos_min), p.pos_max)
        vel_des = vel_des + p.pos_gain * (pos_sp - sim.pos)
    integ = sim.vel_integrator
    if cmd.control_mode == ControlMode.TORQUE_CONTROL:
        torque = cmd.input_torque
        integ = 0.0
    else:
        vel_des = min(max(vel_des, -p.vel_limit), p.vel_limit)
        v_err = vel_des - sim.vel
        torque = cmd.input_torque + p.vel_gain * v_err + integ
        integ = integ + p.vel_integrator_gain * v_err * dt
    saturated = min(max(torque, -p.torque_limit), p.torque_limit)
    if saturated != torque:  # anti-windup: decay the integrator while saturated (as ODrive)
        integ *= 0.99
    return saturated, integ


def axis_step(
    sim: AxisSim,
    cmd: AxisCommand,
    closed_loop: bool,
    p: AxisParams,
    tendon: TendonParams,
    dt: float,
    external_tension: float | None = None,
) -> AxisSim:
    """Advance one axis by ``dt`` s (semi-implicit Euler). The rotor sees the motor torque, the
    tendon load ``-T r`` and viscous friction. ``external_tension`` (N) replaces the spring model
    (hardware-in-the-loop: the tension comes from the simulator). Not closed loop: zero torque.
    """
    if dt <= 0:
        raise ConfigError(f"expected dt > 0 s, got {dt}")
    if closed_loop and sim.error == AxisError.NONE:
        torque, integ = axis_torque_command(sim, cmd, p, dt)
    else:
        torque, integ = 0.0, 0.0
    tension = (
        tendon_tension(sim.pos, sim.vel, tendon) if external_tension is None
        else max(0.0, external_tension)
    )
    load = tension * tendon.spool_radius
    acc_rev = (torque - load - p.viscous_friction * sim.vel) / (p.inertia * TWO_PI)
    vel = sim.vel + acc_rev * dt
    # Coulomb friction, stick-slip: it stops the rotor in this step if it can, else it brakes
    dv_coulomb = p.coulomb_friction / (p.inertia * TWO_PI) * dt
    vel = 0.0 if abs(vel) <= dv_coulomb else vel - math.copysign(dv_coulomb, vel)
    pos = sim.pos + vel * dt
    error = sim.error
    if closed_loop and not (p.pos_min - p.pos_margin <= pos <= p.pos_max + p.pos_margin):
        error = error | AxisError.POSITION_LIMIT_VIOLATION
    return AxisSim(
        pos=pos, vel=vel, vel_integrator=integ, torque_target=torque,
        torque_estimate=torque, error=error,
    )


# --------------------------------------------------------------------------------------------
# Tendon command shaping: travel, speed and tension limits, and keeping every tendon taut
# --------------------------------------------------------------------------------------------


RELEASE_MIN_SPEED = 1e-4  # m/s: the relaxing correction reaches zero in finite time


@dataclass(frozen=True)
class TendonLimits:
    """Limits of the tendon drive. Displacements in m (pull > 0), tensions in N.

    ``taut_gain`` (m/(N s)) is the integral gain of the correction that winds a tendon in while
    its tension is below ``tension_min`` and pays it out while above ``tension_max``; it holds
    within ``hysteresis`` (N) of the edges and relaxes to zero (``release_time_s``) deeper in.
    """

    travel_min: float = -0.03
    travel_max: float = 0.03
    max_speed: float = 0.05
    tension_min: float = 1.0
    tension_max: float = 40.0
    taut_gain: float = 0.02
    max_correction: float = 0.02
    release_time_s: float = 1.0
    hysteresis: float = 0.5

    def __post_init__(self) -> None:
        if not self.travel_min < self.travel_max:
            raise ConfigError(f"expected travel_min < travel_max, got {self.travel_min}, "
                              f"{self.travel_max}")
        if not 0 <= self.tension_min < self.tension_max:
            raise ConfigError(f"expected 0 <= tension_min < tension_max, got "
                              f"{self.tension_min}, {self.tension_max}")
        if self.max_speed <= 0:
            raise ConfigError(f"expected max_speed > 0 m/s, got {self.max_speed}")


def taut_correction_step(correction: NDArray[np.float64], tension: NDArray[np.float64],
                         limits: TendonLimits, dt: float) -> NDArray[np.float64]:
    """One step of the per-tendon displacement correction (m) that keeps tension (N) inside
    ``[tension_min, tension_max]``: below the band it winds in (integral of the deficit), above
    it pays out; within ``hysteresis`` inside either edge it holds, deeper inside it relaxes to
    zero (time constant ``release_time_s``), so a command back inside the band is obeyed."""
    c = np.asarray(correction, dtype=float)
    t = np.asarray(tension, dtype=float)
    if c.shape != t.shape:
        raise ConfigError(f"expected one tension per tendon, got {t.shape} for {c.shape}")
    lo, hi, h = limits.tension_min, limits.tension_max, limits.hysteresis
    low, high = t < lo, t > hi
    hold = ~low & ~high & ((t < lo + h) | (t > hi - h))
    rate = np.where(low, limits.taut_gain * (lo - t),
                    np.where(high, limits.taut_gain * (hi - t),
                             np.where(hold, 0.0, -np.sign(c) * (np.abs(c) / limits.release_time_s
                                                                + RELEASE_MIN_SPEED))))
    out = c + rate * dt
    relaxing = ~low & ~high & ~hold
    out = np.where(relaxing & (np.sign(out) != np.sign(c)), 0.0, out)  # never cross zero
    return np.clip(out, -limits.max_correction, limits.max_correction)


def shape_displacement(target: NDArray[np.float64], previous: NDArray[np.float64],
                       limits: TendonLimits, dt: float) -> tuple[NDArray[np.float64], bool, bool]:
    """Clamp a displacement target (m, pull > 0) to the travel, then rate-limit it from
    ``previous`` to ``max_speed``; returns ``(shaped, travel_clamped, speed_clamped)``."""
    tgt = np.asarray(target, dtype=float)
    prev = np.asarray(previous, dtype=float)
    if tgt.shape != prev.shape:
        raise ConfigError(f"expected {prev.shape} tendon targets, got {tgt.shape}")
    clamped = np.clip(tgt, limits.travel_min, limits.travel_max)
    step = limits.max_speed * dt
    shaped = np.clip(clamped, prev - step, prev + step)
    return shaped, bool(np.any(clamped != tgt)), bool(np.any(shaped != clamped))
