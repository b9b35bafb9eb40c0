"""The kinematic TD-ACM plant: the paper's simulation model (eq:twist_SE3, eq:jacobian_general; s4).

The commanded rates are realised exactly (or through a first-order lag): the UAV position
follows the world velocity command, its yaw the yaw-rate command, roll and pitch stay zero, and
the strain coordinates follow the integrated STRAIN_RATE reference ``q_ref`` of the tendon drive
(:func:`tdacm.actuators.command`). TENDON_DISPLACEMENT commands (what the tendon service sends
its motors, so what hardware-in-the-loop feeds the sim) set the strains the tendons bend, the
coordinates of ``tendon_strains`` (bending), to the least-squares fit of the tendon paths the
pulls give at the preload, ``l(q) = l0 - pull + T_pre / k_t``, by Gauss-Newton with ``G = dl/dq``
over those columns; torsion and extension stay where they are (no tendon length sees torsion,
and an axially stiff rod barely shortens under its tendons). What the fit leaves is tendon
stretch, so the tensions are ``T = max(0, T_pre + k_t (pull - pull_geom(q)))`` with
``pull_geom(q) = l0 - l(q) + T_pre / k_t``: winding all four tendons in tensions the arm
without moving it, paying one out slackens it. This is what lets the tendon service keep its
tendons taut against the plant, and bounds a back-driven spool (at zero tension it stops).

The camera and probe poses come from the constant-strain forward kinematics of
:class:`tdacm.model.system.CoupledSystem`; the contact force from its wall model at that
configuration (``f_n = k_e p + c_e p_dot`` for p >= 0), so a probe pushed into
the wall reads the force of the commanded penetration, with no arm deflection.

Use it where the paper's assumptions hold (every strain actuated and tracked, a UAV velocity
loop much faster than the task); :class:`tdacm.actuators.ActuatedPlant` is the full dynamics
(tendon motors, arm compliance, UAV attitude). Both have the same interface, so the sim service
switches between them with one setting (``dynamics``).

Pure and deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from tdacm.actuators import (
    DriveMode,
    PlantState,
    TendonDriveParams,
    TendonDriveState,
    command,
    initial_drive,
)
from tdacm.devices.odrive import AxisSim, motor_from_tendon
from tdacm.errors import ConfigError
from tdacm.model.system import CoupledSystem, Inputs
from tdacm.quat import quat_to_R, yaw_quat
from tdacm.se3 import yaw_of

Array = NDArray[np.float64]
L = TypeVar("L", float, Array)

MODES: tuple[DriveMode, ...] = ("hold", "strain_rate", "displacement")
"""Arm command modes this plant realises (tendon tension needs the dynamics)."""
GN_ITERATIONS = 3
"""Gauss-Newton steps per displacement step (from the previous step's strains: converged)."""
TENDON_STRAINS: tuple[str, ...] = ("bend_y", "bend_z")
"""Strains a tendon displacement moves in the kinematic plant (module doc)."""


@dataclass(frozen=True)
class KinematicParams:
    """``uav_tau_s``: first-order lag (s) of the UAV velocity and yaw rate (0: exact);
    ``arm_tau_s``: lag (s) of the strains behind ``q_ref`` (0: exact); ``tendon_strains``: the
    strains TENDON_DISPLACEMENT sets (names of ``tdacm.model.params.STRAIN_NAMES``)."""

    uav_tau_s: float = 0.0
    arm_tau_s: float = 0.0
    tendon_strains: tuple[str, ...] = TENDON_STRAINS

    def __post_init__(self) -> None:
        if not (self.uav_tau_s >= 0.0 and self.arm_tau_s >= 0.0):
            raise ConfigError(f"lags must be >= 0 s, got {self}")


def _lag(x: L, target: L, tau: float, dt: float) -> L:
    """One step of a first-order lag of time constant tau (s); tau = 0 passes target through."""
    return target if tau == 0.0 else x + dt / (tau + dt) * (target - x)


class KinematicPlant:
    """Same interface as :class:`tdacm.actuators.ActuatedPlant` (module doc)."""

    modes = MODES

    def __init__(self, system: CoupledSystem, drive: TendonDriveParams | None = None,
                 params: KinematicParams | None = None) -> None:
        self.system = system
        self.drive = drive if drive is not None else TendonDriveParams(
            tendon_stiffness=system.params.arm.tendon_stiffness,
            n_tendons=len(system.params.arm.tendon_angles))
        self.params = params or KinematicParams()
        self.l0 = system.tendon_rest_lengths
        self.tendon_coords = list(system.strain_coords(self.params.tendon_strains))

    def initial(self, **kw: object) -> PlantState:
        """State at rest; ``kw`` go to ``CoupledSystem.initial_state`` (an initial ``q`` is
        also the strain reference, so the arm stays where it starts)."""
        s = self.system.initial_state(**kw)  # type: ignore[arg-type]
        l_q = self.system.tendon_lengths(s.q)
        d = replace(initial_drive(self.drive, self.system.n_q), q_ref=np.array(s.q),
                    setpoint=self.preload_pulls(l_q))
        return PlantState(s, self._geometric(d, l_q), l_q, np.zeros(self.drive.n_tendons))

    def command(self, ps: PlantState, mode: DriveMode, values: Array, dt: float) -> PlantState:
        """HOLD keeps ``q_ref``; STRAIN_RATE integrates it (clipped to ``max_strain_rate``);
        TENDON_DISPLACEMENT sets ``q_ref`` to the strains of those pulls (module doc)."""
        if mode not in MODES:
            raise ConfigError(f"the kinematic plant takes {MODES} arm commands, got {mode!r}")
        d = command(ps.drive, self.drive, mode, values, dt, self.system.tendon_lengths, self.l0)
        if mode == "displacement":
            d = replace(d, q_ref=self.strains_of_pulls(np.array(d.setpoint), np.array(d.q_ref)))
        return replace(ps, drive=d)

    def strains_of_pulls(self, pull: Array, q0: Array) -> Array:
        """Strains (n_q,) whose tendon lengths best fit the spool pulls (n_t,) m at the
        preload, from ``q0``: only the ``tendon_coords`` move (module doc)."""
        target = self.l0 - pull + self.drive.preload / self.drive.tendon_stiffness  # l(q)
        q = np.array(q0, dtype=float)
        c = self.tendon_coords
        for _ in range(GN_ITERATIONS):
            r = target - self.system.tendon_lengths(q)
            G = np.asarray(self.system.tendon_jacobian(q))[:, c]
            q[c] += np.linalg.pinv(G, rcond=1e-9) @ r
        return q

    def preload_pulls(self, l_q: Array) -> Array:
        """(n_t,) m: the pulls that hold every tendon at the preload on the paths ``l_q``
        (``pull_geom`` of the module doc)."""
        return np.asarray(self.l0 - l_q + self.drive.preload / self.drive.tendon_stiffness)

    def tensions(self, pull: Array, l_q: Array) -> tuple[Array, Array]:
        """(tension (n_t,) N, stretch (n_t,) m past the slack length) of tendons wound to
        ``pull`` on the paths ``l_q``: ``T = max(0, k_t (pull - (l0 - l_q)))``, which is
        ``T_pre + k_t (pull - pull_geom)``."""
        stretch = np.asarray(pull, dtype=float) - (self.l0 - np.asarray(l_q))
        return np.maximum(0.0, self.drive.tendon_stiffness * stretch), stretch

    def step(self, ps: PlantState, v_w_cmd: Array, yaw_rate_cmd: float,
             dt: float | None = None) -> PlantState:
        """Advance by ``dt`` s: UAV velocity ``v_w_cmd`` (3,) m/s world and ``yaw_rate_cmd``
        rad/s about world z (through ``uav_tau_s``), strains toward ``q_ref``."""
        h = self.system.params.dt if dt is None else float(dt)
        p, s = self.params, ps.model
        R = quat_to_R(np.array(s.quat_w_uav))
        yaw = yaw_of(R)
        v_w = _lag(R @ np.array(s.eta_uav[3:]), np.asarray(v_w_cmd, dtype=float), p.uav_tau_s, h)
        r = _lag(float(s.eta_uav[2]), float(yaw_rate_cmd), p.uav_tau_s, h)
        yaw += r * h
        R1 = quat_to_R(yaw_quat(yaw))
        q = _lag(np.array(s.q), np.array(ps.drive.q_ref), p.arm_tau_s, h)
        model = self.system.state_from(
            s, p_w_uav=np.array(s.p_w_uav) + v_w * h, quat_w_uav=yaw_quat(yaw),
            eta_uav=np.concatenate([[0.0, 0.0, r], R1.T @ v_w]), q=q,
            q_dot=(q - np.array(s.q)) / h, t_ns=s.t_ns + round(h * 1e9))
        l_q = self.system.tendon_lengths(q)
        # STRAIN_RATE realises the strains with the tendons at their preload (the paper's
        # model); DISPLACEMENT and HOLD leave the spools where they were put
        drive = (self._geometric(ps.drive, l_q) if ps.drive.mode == "strain_rate"
                 else self._wound(ps.drive, l_q))
        return PlantState(model, drive, l_q, (l_q - ps.l_q) / h, ps.step + 1)

    def inputs(self, ps: PlantState) -> Inputs:
        """Tendon tensions for ``observe`` (the preload: the kinematic arm needs no tension)."""
        return Inputs(arm_mode="tension", arm_values=np.array(ps.drive.tension))

    def _geometric(self, d: TendonDriveState, l_q: Array) -> TendonDriveState:
        """Spools at the pulls that keep every tendon at its preload on the path ``l_q``."""
        pull = self.preload_pulls(l_q)
        axes = tuple(AxisSim(pos=motor_from_tendon(float(x), self.drive.spool_radius))
                     for x in pull)
        return replace(d, axes=axes, tension=np.full(len(pull), self.drive.preload),
                       elongation=np.full(len(pull), self.drive.preload
                                          / self.drive.tendon_stiffness))

    def _wound(self, d: TendonDriveState, l_q: Array) -> TendonDriveState:
        """Spools at the commanded pulls (displacement, and the hold after it), tensions from
        the stretch they leave on the paths ``l_q``."""
        pull = np.asarray(d.setpoint, dtype=float)
        tension, stretch = self.tensions(pull, l_q)
        axes = tuple(AxisSim(pos=motor_from_tendon(float(x), self.drive.spool_radius))
                     for x in pull)
        return replace(d, axes=axes, tension=tension, elongation=stretch)
