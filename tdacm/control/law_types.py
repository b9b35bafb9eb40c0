"""The types every hybrid law shares (paper eq:final_control_law): the shared parameters
(:class:`HybridParams`), one step's inputs (:class:`ControlInputs`), the explicit memory
(:class:`ControllerState`, :class:`ClosingHistory`), one step's output (:class:`ControlOutput`)
and the interface (:class:`HybridController`). Re-exported by :mod:`tdacm.control.laws`, where
the laws are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from tdacm.control.compliant import CompliantParams
from tdacm.control.fastpath import Last
from tdacm.control.linalg import Q_NORMAL, DampingParams, PinvReport
from tdacm.errors import ConfigError, NumericalError, ShapeError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class HybridParams:
    """What every controller shares: k_e_hat (N/m), Q (6,) of eq:force_rate (camera), pseudo-inverse
    damping, the projection variant switch, the number of line ids, the contact threshold (N),
    and ``closing_speed_max`` (m/s; 0: the law as printed): a commanded camera twist that would
    close on the wall faster (Q V_cam, the rate of penetration) is scaled down to it, direction
    kept. It bounds the force overshoot a loop delay causes to k_e v_max delay (5 mm/s and
    50 ms: 2.5 N at 1e4 N/m), for the first impact and for every re-contact.
    ``compliant``: the composition for the compliant plant (force through the UAV's
    translation, approach cap, rate action on the chain; :mod:`tdacm.control.compliant`);
    None: the law as printed."""

    k_e_hat: float = 1e4
    Q: tuple[float, ...] = tuple(Q_NORMAL)
    damping: DampingParams = field(default_factory=DampingParams)
    vision_projection: bool = False
    n_lines_max: int = 8
    contact_threshold: float = 0.0
    closing_speed_max: float = 0.0
    compliant: CompliantParams | None = None

    def __post_init__(self) -> None:
        if not self.k_e_hat > 0.0:
            raise ConfigError(f"k_e_hat must be > 0 N/m, got {self.k_e_hat}")
        if len(self.Q) != 6:
            raise ShapeError(f"expected Q of 6 entries, got {len(self.Q)}")
        if self.n_lines_max < 1:
            raise ConfigError(f"n_lines_max must be >= 1, got {self.n_lines_max}")
        if not self.closing_speed_max >= 0.0:
            raise ConfigError(f"closing_speed_max must be >= 0 m/s, got {self.closing_speed_max}")


@dataclass(frozen=True)
class ControlInputs:
    """One controller step, everything from message stamps.

    dt: s since the previous step; e_s: (2N,) = s_d - s wrapped (rows theta, rho per line);
    s_d_dot: (2N,); L: (2N, 6) stacked interaction matrix at s, camera twist [w; v] in `camera`;
    J_t: (6, n_u) camera twist per controllable rate, or None when the controllable rates are
    the camera twist itself (the ideal camera plant); f_n, f_dn (N), f_dn_dot (N/s);
    line_ids: (N,) ids in [0, n_lines_max) of the lines in e_s, in order; vision_held: the
    features stopped updating (older than the core's ``vision_hold_s``), so every controller
    drops its e_s feedback (u_s = s_d_dot, the feed-forward only) and freezes its vision-side
    memory, while the force channel goes on: servoing on an image that no longer moves with
    the camera would integrate a stale error into the motion. rates_meas: (n_u,) the measured
    controllable rates in J_t's column order ([v_w m/s, yaw rate rad/s about world z, strain
    rates] for the model Jacobian), or None; only the rate action of
    ``HybridParams.compliant`` reads it.

    The arrays are read, never written: a step reuses what it derived from the very array
    objects it saw before (pseudo-inverses, sums, shaped errors; :mod:`tdacm.control.fastpath`),
    so an array must not be changed in place between steps (the core's are read-only).
    """

    dt: float
    e_s: Array
    s_d_dot: Array
    L: Array
    J_t: Array | None
    f_n: float
    f_dn: float
    f_dn_dot: float
    line_ids: tuple[int, ...]
    vision_held: bool = False
    rates_meas: Array | None = None

    def validate(self, n_lines_max: int) -> None:
        # the arrays' checks and sums are kept while they are the same objects (the core's
        # force loop passes the same ones between lines/state events; fastpath)
        a, j, r = _ARRAY_SUMS.get(
            (self.e_s, self.s_d_dot, self.L, self.J_t, self.rates_meas, self.line_ids,
             n_lines_max), lambda: self._array_sums(n_lines_max))
        if not self.dt > 0.0:
            raise ShapeError(f"expected dt > 0 s, got {self.dt}")
        total = a
        total += self.f_n + self.f_dn + self.f_dn_dot
        if j is not None:
            total += j
        if r is not None:
            total += r
        if not math.isfinite(total):
            raise NumericalError("controller inputs contain NaN or inf")

    def _array_sums(self, n_lines_max: int) -> tuple[float, float | None, float | None]:
        """The shape and id checks of :meth:`validate`, and the sums of (e_s, s_d_dot, L),
        J_t and rates_meas its finiteness test adds up (in its order)."""
        n = len(self.line_ids)
        if n == 0:
            raise ShapeError("expected at least one line, got none")
        if self.e_s.shape != (2 * n,) or self.s_d_dot.shape != (2 * n,):
            raise ShapeError(
                f"expected e_s and s_d_dot of shape ({2 * n},) for {n} lines, got "
                f"{self.e_s.shape} and {self.s_d_dot.shape}"
            )
        if self.L.shape != (2 * n, 6):
            raise ShapeError(f"expected L of shape ({2 * n}, 6), got {self.L.shape}")
        if self.J_t is not None and (self.J_t.ndim != 2 or self.J_t.shape[0] != 6):
            raise ShapeError(f"expected J_t of shape (6, n_u), got {self.J_t.shape}")
        ids = self.line_ids
        if len(set(ids)) != n or min(ids) < 0 or max(ids) >= n_lines_max:
            raise ShapeError(f"expected distinct line ids in [0, {n_lines_max}), got {ids}")
        a = float(np.sum(self.e_s) + np.sum(self.s_d_dot) + np.sum(self.L))
        j = None if self.J_t is None else float(np.sum(self.J_t))
        r = None if self.rates_meas is None else float(np.sum(self.rates_meas))
        return a, j, r


_ARRAY_SUMS: Last[tuple[float, float | None, float | None]] = Last()


@dataclass(frozen=True)
class ClosingHistory:
    """The commanded penetration of :mod:`tdacm.control.delay`: t (s, the sum of the steps'
    dt), X (m, the integral of Q V_cam), v (m/s, the last Q V_cam, held until the next step),
    past ((t, X) of earlier steps, oldest first, as far back as the loop delay)."""

    t: float = 0.0
    X: float = 0.0
    v: float = 0.0
    past: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class ControllerState:
    """Explicit controller memory, per line id where per line (2 rows per id).

    W_hat_s (n_phi_s, 2 n_lines_max), W_hat_f (n_phi_f,), int_e_s (2 n_lines_max,),
    int_e_f (N s), e_s_prev (2 n_lines_max,), e_s_prev_valid (n_lines_max,) bool,
    e_s_dot_filt (2 n_lines_max,), steps (count); closing: the loop-delay compensation's memory
    (untouched by the laws themselves).
    """

    W_hat_s: Array
    W_hat_f: Array
    int_e_s: Array
    int_e_f: float
    e_s_prev: Array
    e_s_prev_valid: Array
    e_s_dot_filt: Array
    steps: int = 0
    closing: ClosingHistory = field(default_factory=ClosingHistory)


@dataclass(frozen=True)
class ControlOutput:
    """q_dot_des (n_u,) controllable rates; V_cam_cmd (6,) [w; v] in `camera`; the errors, the
    estimates, lambda_1 (6,), the pseudo-inverse reports, the command parts and whether the
    controller saw contact; v_f (m/s): the force speed along Q the command carries
    (k_e_hat^-1 u_f + r_f, after the compliant option's approach cap)."""

    q_dot_des: Array
    V_cam_cmd: Array
    e_s: Array
    e_f: float
    Delta_hat_s: Array
    Delta_hat_f: float
    lambda_1: Array
    L_report: PinvReport
    J_report: PinvReport
    u_s: Array
    u_f: float
    r_f: float
    in_contact: bool
    v_f: float = 0.0

    @property
    def damped(self) -> bool:
        """Whether a damped pseudo-inverse applied to L or J_t in this step."""
        return self.L_report.damped or self.J_report.damped


Step = tuple[ControllerState, ControlOutput]


class HybridController(Protocol):
    """The interface every controller shares."""

    @property
    def params(self) -> HybridParams: ...

    def init_state(self) -> ControllerState: ...

    def step(self, state: ControllerState, inp: ControlInputs) -> Step: ...
