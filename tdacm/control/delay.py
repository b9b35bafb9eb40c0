"""Loop-delay compensation of the force channel: a Smith predictor on the contact stiffness.

Over a bus, a command reaches the plant ``tau`` seconds (of stamp time) after the wrench it
answers was sensed, so every wrench the law sees lags the commands still in flight. The law's
own contact model (f_n = k_e penetration, the penetration rate Q V_cam; paper eq:force_rate) says how
much force those commands will add once they act:

    f_n_pred(t) = f_n(t) + k_e_hat * integral_{t - tau}^{t} Q V_cam dt,

with V_cam the commanded camera twist, held between steps. The law is stepped on f_n_pred
instead of f_n: on a dead-time plant with k_e_hat = k_e it then sees the force its commands
lead to, as a delay-free loop would (tests/control/test_delay.py), and a wrong ``tau`` leaves a
dead time of about |tau - tau_true| in the loop instead of tau_true. Out of contact (f_n at or
below the contact threshold) nothing is predicted: the wall's position is not known before it
is touched, and a first impact is bounded by ``closing_speed_max`` instead.

The force limit, the modes and the reported f_n of :mod:`tdacm.control.core` stay on the
measured force; only the law's e_f uses the prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tdacm.control.fastpath import evolve
from tdacm.control.laws import (
    ClosingHistory,
    ControlInputs,
    ControllerState,
    HybridController,
    HybridParams,
    Step,
)
from tdacm.errors import ConfigError


def advance(h: ClosingHistory, dt: float, tau: float) -> ClosingHistory:
    """``h`` ``dt`` s later, the last command held meanwhile; keeps the steps covering ``tau``
    (the newest one at or before ``t - tau`` included, to interpolate from)."""
    t, X = h.t + dt, h.X + h.v * dt
    past = (*h.past, (h.t, h.X))
    i = 0
    while i + 1 < len(past) and past[i + 1][0] <= t - tau:
        i += 1
    return ClosingHistory(t=t, X=X, v=h.v, past=past[i:])


def in_flight(h: ClosingHistory, tau: float) -> float:
    """X(t) - X(t - tau) (m): the penetration commanded in the last ``tau`` s. X is linear
    between steps (a command is held until the next), so the interpolation is exact; before
    the first step nothing was commanded."""
    if not h.past:
        return h.X
    # np.interp holds the first point before it: at the start that is the first step, (0, 0)
    ts = [p[0] for p in h.past] + [h.t]
    Xs = [p[1] for p in h.past] + [h.X]
    return h.X - float(np.interp(h.t - tau, ts, Xs))


def predicted_force(k_e_hat: float, h: ClosingHistory, f_n: float, tau: float,
                    contact_threshold: float) -> float:
    """f_n_pred (N): ``f_n`` plus the force the commands of the last ``tau`` s will add at
    ``k_e_hat`` (N/m), in contact (f_n above ``contact_threshold`` N) only, never below 0 (a
    predicted lift-off is no contact, not a pull)."""
    if not f_n > contact_threshold:
        return f_n
    return max(0.0, f_n + k_e_hat * in_flight(h, tau))


@dataclass(frozen=True)
class DelayCompensated:
    """``inner`` stepped on :func:`predicted_force` for a loop delay of ``delay_s`` (s).

    ``contact_threshold_N``: f_n above it is contact, above the F/T noise (the laws' own
    threshold is 0 N, on which noise near lift-off would switch the prediction on and off).
    The same interface as every law (:class:`tdacm.control.laws.HybridController`); its memory
    is ``ControllerState.closing``, which the laws carry along untouched.
    """

    inner: HybridController
    delay_s: float
    contact_threshold_N: float = 0.1

    def __post_init__(self) -> None:
        if not self.delay_s > 0.0:
            raise ConfigError(f"delay compensation needs delay_s > 0 s, got {self.delay_s}")
        if not self.contact_threshold_N >= 0.0:
            raise ConfigError(f"contact_threshold_N must be >= 0 N, got {self.contact_threshold_N}")

    @property
    def params(self) -> HybridParams:
        return self.inner.params

    def init_state(self) -> ControllerState:
        return self.inner.init_state()

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, tau = self.params, self.delay_s
        h = advance(state.closing, inp.dt, tau)
        f_pred = predicted_force(p.k_e_hat, h, inp.f_n, tau, self.contact_threshold_N)
        st, out = self.inner.step(state, evolve(inp, f_n=f_pred))
        v = float(np.asarray(p.Q, dtype=float) @ out.V_cam_cmd)  # m/s into the wall
        return evolve(st, closing=evolve(h, v=v)), out
