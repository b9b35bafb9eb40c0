"""Tendon drive of the simulator: arm commands -> tendon motors (position loops) -> tensions.

The hardware path (``services/tendons``) is: an ``arm/cmd`` (strain rates, tendon displacements
or tensions) becomes one setpoint per ODrive axis; each axis runs its cascaded position ->
velocity -> torque loop with travel, velocity and torque limits; its spool winds a tendon, whose
tension loads the rotor and bends the arm. This module models that chain with the ODrive axis
model of :mod:`tdacm.devices.odrive` so that the simulated arm sees what the real one sees:
lag, saturation, slack tendons and stalled motors.

Tendon tension (series elastic tendon of stiffness ``k_t``, damping ``c_t``)::

    e_i = pull_i - (l0_i - l_i(q))             elongation: spool pull minus path shortening (m)
    T_i = max(0, k_t e_i + c_t e_dot_i)         (N); a tendon cannot push

the same law as the model's ``arm_mode="displacement"`` (``tdacm.model.system.Inputs``), so the
dynamics receive ``arm_mode="tension"`` with these ``T_i`` and the motors feel them as load.

Command modes (``tdacm.v1.ArmCommand.Mode``):

* ``HOLD``: keep the motor setpoints where they are (initially: the preload, tendons taut).
* ``STRAIN_RATE``: integrate ``q_ref += q_dot dt``; setpoints ``pull = l0 - l(q_ref) + T_pre/k_t``,
  the spool pulls that give the arm the path lengths of ``q_ref`` plus a preload tension.
* ``TENDON_DISPLACEMENT``: setpoints ``pull = values`` (m, pull > 0), clamped to the travel.
* ``TENDON_TENSION``: torque control, ``tau = T r``, clamped to the torque limit.

Pure and deterministic: every function maps (state, inputs) to a new state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tdacm import _drive_kernels as dk
from tdacm.devices.odrive import (
    TWO_PI,
    AxisError,
    AxisParams,
    AxisSim,
    motor_from_tendon,
    tendon_from_motor,
)
from tdacm.errors import ConfigError, NumericalError, ShapeError
from tdacm.model.basis import XI_STAR
from tdacm.model.system import CoupledSystem, Inputs, State

Array = NDArray[np.float64]
DriveMode = Literal["hold", "strain_rate", "displacement", "tension"]
MODES: tuple[DriveMode, ...] = ("hold", "strain_rate", "displacement", "tension")


@dataclass(frozen=True)
class TendonDriveParams:
    """Tendon motors and tendons. ``axis``: ODrive-like loop and rotor (rev, N m units);
    ``spool_radius`` m; ``tendon_stiffness`` N/m and ``tendon_damping`` N s/m of each tendon;
    ``preload`` N: tension kept by HOLD at start and by STRAIN_RATE; ``n_tendons``;
    ``max_strain_rate`` (1/m/s or 1/s): STRAIN_RATE commands are clipped to it."""

    axis: AxisParams = field(default_factory=lambda: AxisParams(
        pos_gain=40.0, vel_gain=0.08, vel_integrator_gain=0.4, vel_limit=10.0,
        torque_limit=0.5, inertia=5e-5, pos_min=-2.0, pos_max=2.0, pos_margin=0.25))
    spool_radius: float = 0.01
    tendon_stiffness: float = 2000.0
    tendon_damping: float = 2.0
    preload: float = 0.5
    n_tendons: int = 4
    max_strain_rate: float = 20.0

    def __post_init__(self) -> None:
        for name in ("spool_radius", "tendon_stiffness"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"TendonDriveParams.{name}: expected > 0, got "
                                  f"{getattr(self, name)}")
        for name in ("tendon_damping", "preload", "max_strain_rate"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"TendonDriveParams.{name}: expected >= 0, got "
                                  f"{getattr(self, name)}")
        if self.n_tendons < 1:
            raise ConfigError(f"TendonDriveParams.n_tendons: expected >= 1, got {self.n_tendons}")

    @property
    def pull_min(self) -> float:
        """m: least spool pull the axis travel allows (pull > 0 winds the tendon)."""
        return tendon_from_motor(self.axis.pos_min, self.spool_radius)

    @property
    def pull_max(self) -> float:
        return tendon_from_motor(self.axis.pos_max, self.spool_radius)

    @property
    def tension_max(self) -> float:
        """N: the tension one motor can hold at its torque limit (it is back-driven above)."""
        return self.axis.torque_limit / self.spool_radius


@dataclass(frozen=True)
class TendonDriveState:
    """``axes``: one ODrive axis state per tendon; ``mode``; ``setpoint`` (n_t,) m (position
    modes) or N (tension mode); ``q_ref`` (n_q,) the integrated strain reference (STRAIN_RATE);
    ``pull_offset`` (n_t,) m added to the STRAIN_RATE setpoints so that entering that mode is
    bumpless; ``tension`` (n_t,) N and ``elongation`` (n_t,) m of the last evaluation;
    ``spool_radius`` m."""

    axes: tuple[AxisSim, ...]
    mode: DriveMode
    setpoint: Array
    q_ref: Array
    pull_offset: Array
    tension: Array
    elongation: Array
    spool_radius: float

    @property
    def pull(self) -> Array:
        """(n_t,) m: tendon displacement wound on each spool (pull > 0)."""
        return np.array([tendon_from_motor(a.pos, self.spool_radius) for a in self.axes])

    @property
    def pull_rate(self) -> Array:
        """(n_t,) m/s."""
        return np.array([tendon_from_motor(a.vel, self.spool_radius) for a in self.axes])

    @property
    def errors(self) -> int:
        """OR of the axes' ODrive error bits (0 = none)."""
        out = 0
        for a in self.axes:
            out |= int(a.error)
        return out


def _ro(a: object) -> Array:
    x = np.array(a, dtype=np.float64)
    x.setflags(write=False)
    return x


def _own(a: Array) -> Array:
    """Freeze a fresh array without copying it."""
    a.setflags(write=False)
    return a


def initial_drive(p: TendonDriveParams, n_q: int) -> TendonDriveState:
    """Motors at the preload pull (tendons taut at ``preload`` N on a straight arm), HOLD."""
    pull0 = p.preload / p.tendon_stiffness
    pos0 = motor_from_tendon(pull0, p.spool_radius)
    axes = tuple(AxisSim(pos=pos0) for _ in range(p.n_tendons))
    n_t = p.n_tendons
    return TendonDriveState(axes, "hold", _ro(np.full(n_t, pull0)), _ro(np.zeros(n_q)),
                            _ro(np.zeros(n_t)), _ro(np.full(n_t, p.preload)),
                            _ro(np.full(n_t, pull0)), p.spool_radius)


def command(
    st: TendonDriveState,
    p: TendonDriveParams,
    mode: DriveMode,
    values: Array,
    dt: float,
    tendon_lengths: Callable[[Array], Array],
    l0: Array,
    kernel: tuple | None = None,
) -> TendonDriveState:
    """Apply one arm command for a step of ``dt`` s: update setpoints (and ``q_ref``).

    ``values``: q_dot (n_q,) for strain_rate, pulls (n_t,) m for displacement, tensions (n_t,)
    N for tension, ignored for hold. ``tendon_lengths(q) -> (n_t,)`` m and ``l0`` (n_t,) m
    the straight-arm lengths (``CoupledSystem.tendon_lengths``, ``tendon_rest_lengths``).
    ``kernel``: (xi_star, Bn, w, tendon offsets) of the model behind ``tendon_lengths``, for
    the compiled STRAIN_RATE path (:class:`ActuatedPlant` passes them).
    """
    if mode not in MODES:
        raise ConfigError(f"expected a drive mode in {MODES}, got {mode!r}")
    v = np.asarray(values, dtype=np.float64)
    n_t = p.n_tendons
    if mode == "hold":
        sp = st.pull if st.mode == "tension" else st.setpoint
        return replace(st, mode="hold", setpoint=_ro(sp))
    if mode == "strain_rate":
        if v.shape != st.q_ref.shape:
            raise ShapeError(f"strain_rate: expected {st.q_ref.shape[0]} strain rates, "
                             f"got {v.size}")
        pre = p.preload / p.tendon_stiffness
        offset = st.pull_offset
        if st.mode != "strain_rate":  # bumpless: continue from the pulls held now
            held = st.pull if st.mode == "tension" else st.setpoint
            offset = _ro(held - (l0 - tendon_lengths(st.q_ref) + pre))
        if kernel is not None:  # the same operations compiled (tdacm._drive_kernels)
            out = dk.strain_rate_setpoints(_frozen(st.q_ref), _frozen(v),
                                           float(p.max_strain_rate), float(dt), pre,
                                           _frozen(offset), l0, p.pull_min, p.pull_max, *kernel)
            out.setflags(write=False)
            n_q = st.q_ref.shape[0]
            return TendonDriveState(st.axes, mode, out[n_q:], out[:n_q], offset, st.tension,
                                    st.elongation, st.spool_radius)
        q_ref = _own(st.q_ref + np.clip(v, -p.max_strain_rate, p.max_strain_rate) * dt)
        sp = np.clip(l0 - tendon_lengths(q_ref) + pre + offset, p.pull_min, p.pull_max)
        return replace(st, mode=mode, setpoint=_own(sp), q_ref=q_ref, pull_offset=offset)
    if v.shape != (n_t,):
        raise ShapeError(f"{mode}: expected {n_t} tendon values, got {v.size}")
    lo, hi = (p.pull_min, p.pull_max) if mode == "displacement" else (0.0, p.tension_max)
    return replace(st, mode=mode, setpoint=_ro(np.clip(v, lo, hi)))


def tendon_tension(
    pull: Array, pull_rate: Array, l_q: Array, l_q_dot: Array, l0: Array, p: TendonDriveParams
) -> tuple[Array, Array]:
    """(tension (n_t,) N, elongation (n_t,) m) of the series-elastic tendons (module doc).

    ``pull``, ``pull_rate``: spool side (m, m/s); ``l_q``, ``l_q_dot``: path lengths of the
    arm's configuration and their rates (m, m/s); ``l0``: straight-arm lengths (m).
    """
    e = pull - (l0 - l_q)
    e_dot = pull_rate + l_q_dot
    T = np.maximum(0.0, p.tendon_stiffness * e + p.tendon_damping * e_dot)
    T[e <= 0.0] = 0.0  # slack: no tension, whatever the rate
    return T, e


def drive_step(st: TendonDriveState, p: TendonDriveParams, tension: Array, dt: float,
               elongation: Array | None = None) -> TendonDriveState:
    """Advance the motors by ``dt`` s under the tendon ``tension`` (n_t,) N they hold; with
    ``elongation`` (n_t,) m also record both (:func:`with_tension`) in the same copy.

    Every axis is :func:`tdacm.devices.odrive.axis_step`, closed loop: position control on the
    setpoint's motor angle, or torque control on ``setpoint * r`` in tension mode, under the
    given tension. The same float operations in the same order, written out on plain floats:
    bit for bit the same states (tests/sim/test_sim_actuators.py) at 0.55 x the cost of
    building an ``AxisCommand`` and calling axis_step per axis (30 against 55 us for four axes;
    numpy on four elements costs more than either: 91 us)."""
    if tension.shape != (p.n_tendons,):
        raise ShapeError(f"expected {p.n_tendons} tensions, got {tension.shape}")
    if dt <= 0:
        raise ConfigError(f"expected dt > 0 s, got {dt}")
    ax, r = p.axis, p.spool_radius
    if r <= 0:
        raise ConfigError(f"expected a spool radius > 0 m, got {r}")
    torque_mode = st.mode == "tension"
    rev_per_m = TWO_PI * r
    two_pi_inertia = ax.inertia * TWO_PI
    dv_coulomb = ax.coulomb_friction / two_pi_inertia * dt
    lo, hi = ax.pos_min - ax.pos_margin, ax.pos_max + ax.pos_margin
    tl, vl = ax.torque_limit, ax.vel_limit
    axes = []
    for a, sp, ten in zip(st.axes, st.setpoint.tolist(), tension.tolist(), strict=True):
        pos, vel = a.pos, a.vel
        if a.error != AxisError.NONE:
            torque = integ = 0.0
        else:
            if torque_mode:
                torque, integ = sp * r, 0.0
            else:
                pos_sp = min(max(sp / rev_per_m, ax.pos_min), ax.pos_max)
                vel_des = min(max(0.0 + ax.pos_gain * (pos_sp - pos), -vl), vl)
                v_err = vel_des - vel
                torque = 0.0 + ax.vel_gain * v_err + a.vel_integrator
                integ = a.vel_integrator + ax.vel_integrator_gain * v_err * dt
            saturated = min(max(torque, -tl), tl)
            if saturated != torque:  # anti-windup, as ODrive
                integ *= 0.99
            torque = saturated
        load = max(0.0, ten) * r
        vel = vel + (torque - load - ax.viscous_friction * vel) / two_pi_inertia * dt
        vel = 0.0 if abs(vel) <= dv_coulomb else vel - math.copysign(dv_coulomb, vel)
        pos = pos + vel * dt
        error = a.error if lo <= pos <= hi else a.error | AxisError.POSITION_LIMIT_VIOLATION
        axes.append(AxisSim(pos, vel, integ, torque, torque, error))
    # the constructor, not dataclasses.replace (4 us of the 34)
    return TendonDriveState(tuple(axes), st.mode, st.setpoint, st.q_ref, st.pull_offset,
                            _ro(tension), st.elongation if elongation is None
                            else _ro(elongation), st.spool_radius)


def with_tension(st: TendonDriveState, tension: Array, elongation: Array) -> TendonDriveState:
    """A copy holding the latest tension/elongation evaluation."""
    return replace(st, tension=_ro(tension), elongation=_ro(elongation))


def clear_errors(st: TendonDriveState) -> TendonDriveState:
    """Clear the axes' error latches (ODrive Clear_Errors)."""
    return replace(st, axes=tuple(replace(a, error=AxisError.NONE) for a in st.axes))


# ----------------------------------------------------------------- the actuated plant


def _frozen(a: Array) -> Array:
    """``a``, or a read-only view of it: the compiled kernels see one array type (numba
    compiles once per read-only flag)."""
    if not a.flags.writeable:
        return a
    v = a.view()
    v.setflags(write=False)
    return v


def _axes_arrays(axes: tuple[AxisSim, ...]) -> tuple[Array, Array]:
    """(3, n_t) [pos; vel; vel_integrator] and (n_t,) error bits (as floats), read-only."""
    a = np.array([[x.pos for x in axes], [x.vel for x in axes],
                  [x.vel_integrator for x in axes]], dtype=np.float64)
    e = np.array([float(int(x.error)) for x in axes])
    a.setflags(write=False)
    e.setflags(write=False)
    return a, e


def _axis(pos: float, vel: float, integ: float, torque: float, error: int,
          was: AxisError) -> AxisSim:
    """AxisSim(pos, vel, integ, torque, torque, error) without the frozen dataclass's
    __init__; the previous error object kept while its bits are the same."""
    a = AxisSim.__new__(AxisSim)
    a.__dict__.update(pos=pos, vel=vel, vel_integrator=integ, torque_target=torque,
                      torque_estimate=torque, error=was if error == int(was) else
                      AxisError(error))
    return a


@dataclass(frozen=True)
class PlantState:
    """Coupled model state + tendon drive state. ``l_q`` (n_t,) m tendon path lengths at
    ``model.q`` and ``l_q_dot`` (n_t,) m/s their rate (backward difference over the last step);
    ``step`` counts steps since the start."""

    model: State
    drive: TendonDriveState
    l_q: Array
    l_q_dot: Array
    step: int = 0


class ActuatedPlant:
    """The coupled UAV + arm model driven through the tendon motors (module doc).

    ``system``: a :class:`tdacm.model.system.CoupledSystem`; ``drive``: motor and tendon
    parameters (default: :class:`TendonDriveParams` with the model's tendon stiffness).
    """

    modes = MODES

    def __init__(self, system: CoupledSystem, drive: TendonDriveParams | None = None) -> None:
        self.system = system
        self.drive = drive if drive is not None else TendonDriveParams(
            tendon_stiffness=system.params.arm.tendon_stiffness,
            n_tendons=len(system.params.arm.tendon_angles))
        self.l0 = system.tendon_rest_lengths
        if self.l0.shape != (self.drive.n_tendons,):
            raise ConfigError(f"the arm has {self.l0.size} tendons, the drive "
                              f"{self.drive.n_tendons}")
        ax, dr = self.drive.axis, self.drive
        # the compiled step's parameters (tdacm._drive_kernels) and tendon-length terms
        self._dp = np.array([dr.spool_radius, dr.tendon_stiffness, dr.tendon_damping,
                             ax.pos_gain, ax.vel_gain, ax.vel_integrator_gain, ax.vel_limit,
                             ax.torque_limit, ax.inertia, ax.pos_min, ax.pos_max, ax.pos_margin,
                             ax.coulomb_friction, ax.viscous_friction,
                             float(AxisError.POSITION_LIMIT_VIOLATION)])
        self._tendon_kernel = (XI_STAR, system.disc.Bn, system.disc.w, system._td)
        # (the axes a step returned, their arrays): the next step starts from them
        self._last_axes: tuple[object, Array, Array] = (None, np.zeros((3, 0)), np.zeros(0))

    def initial(self, **kw: object) -> PlantState:
        """Initial plant state; ``kw`` go to ``CoupledSystem.initial_state``."""
        s = self.system.initial_state(**kw)  # type: ignore[arg-type]
        return PlantState(s, initial_drive(self.drive, self.system.n_q),
                          _ro(self.system.tendon_lengths(s.q)), _ro(np.zeros(self.drive.n_tendons)))

    def command(self, ps: PlantState, mode: DriveMode, values: Array, dt: float) -> PlantState:
        """Apply an arm command (see :func:`command`) for the coming step of ``dt`` s."""
        d = command(ps.drive, self.drive, mode, values, dt, self.system.tendon_lengths, self.l0,
                    self._tendon_kernel)
        return PlantState(ps.model, d, ps.l_q, ps.l_q_dot, ps.step)

    def step(self, ps: PlantState, v_w_cmd: Array, yaw_rate_cmd: float,
             dt: float | None = None) -> PlantState:
        """One step: tendon tensions from (motors, arm), the model under them, the motors.

        ``v_w_cmd`` (3,) m/s world and ``yaw_rate_cmd`` rad/s go to the UAV inner loop.
        Compiled (:func:`tdacm._drive_kernels.plant_step`); :meth:`step_python` is the same
        step in Python and numpy, bit for bit (tests/model/test_step_golden.py).
        """
        h = self.system.params.dt if dt is None else float(dt)
        d = ps.drive
        v = np.array(v_w_cmd, dtype=np.float64)
        S = self.system
        if not h > 0 or v.shape != (3,) or d.spool_radius != self.drive.spool_radius:
            return self.step_python(ps, v_w_cmd, yaw_rate_cmd, dt)  # which raises
        S._check(ps.model)
        last = self._last_axes
        axes, err = (last[1], last[2]) if last[0] is d.axes else _axes_arrays(d.axes)
        out, ok = dk.plant_step(S.packed(ps.model), axes, err, _frozen(d.setpoint),
                                d.mode == "tension", _frozen(ps.l_q), _frozen(ps.l_q_dot),
                                self._dp, v, float(yaw_rate_cmd), h,
                                S.params.theta, S.fixed_base, S.uav_control, *S._consts)
        if not ok:
            raise NumericalError(f"the step diverged at t = {ps.model.t_ns * 1e-9:.4f} s")
        out.setflags(write=False)
        m, nt = 21 + 2 * S.n_q, self.drive.n_tendons
        s = S.unpacked(out[:m], ps.model.t_ns + round(h * 1e9))
        vals = out[m:m + 5 * nt].tolist()
        new_axes = tuple(_axis(vals[i], vals[nt + i], vals[2 * nt + i], vals[3 * nt + i],
                               int(vals[4 * nt + i]), a.error) for i, a in enumerate(d.axes))
        self._last_axes = (new_axes, out[m:m + 3 * nt].reshape(3, nt), out[m + 4 * nt:m + 5 * nt])
        k = m + 5 * nt
        nd = TendonDriveState(new_axes, d.mode, d.setpoint, d.q_ref, d.pull_offset,
                              out[k:k + nt], out[k + nt:k + 2 * nt], d.spool_radius)
        return PlantState(s, nd, out[k + 2 * nt:k + 3 * nt], out[k + 3 * nt:k + 4 * nt],
                          ps.step + 1)

    def step_python(self, ps: PlantState, v_w_cmd: Array, yaw_rate_cmd: float,
                    dt: float | None = None) -> PlantState:
        """:meth:`step` in Python and numpy (its checks and errors first)."""
        h = self.system.params.dt if dt is None else float(dt)
        d = ps.drive
        T, e = tendon_tension(d.pull, d.pull_rate, ps.l_q, ps.l_q_dot, self.l0, self.drive)
        # CoupledSystem.step with Inputs(v_w_cmd, yaw_rate_cmd, "tension", T), without their
        # per-step conversion: a third of a step's CPU at 1 kHz (benchmarks/sim_rtf.py)
        s = self.system.step_tension(ps.model, np.array(v_w_cmd, dtype=np.float64),
                                     float(yaw_rate_cmd), T, h)
        d = drive_step(d, self.drive, T, h, elongation=e)
        l_q = _own(self.system.tendon_lengths(s.q))
        return PlantState(s, d, l_q, _own((l_q - ps.l_q) / h), ps.step + 1)

    def inputs(self, ps: PlantState) -> Inputs:
        """The model inputs of the last step (for ``observe``): tendon tensions, no commands."""
        return Inputs(arm_mode="tension", arm_values=np.array(ps.drive.tension))
