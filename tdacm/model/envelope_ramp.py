"""Ramp validation of the capability envelope: a slow push on the full dynamics, and where
the chain runs away (the dynamic counterpart of :func:`tdacm.model.envelope.critical_load`).

Pure numerics over ``tdacm.model`` and ``tdacm.actuators``; deterministic. Units SI.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from tdacm.errors import ConfigError
from tdacm.model import _kernels as kn
from tdacm.model.params import SimParams
from tdacm.model.static_chain import _UAV_LOOP_DT, Array, Equilibrium, StaticChain
from tdacm.se3 import yaw_of

if TYPE_CHECKING:
    from tdacm.actuators import PlantState
    from tdacm.model.system import State

_RAMP_SETTLE_S = 2.0
"""s: the ramp's divergence checks start after the kick and the first touch have settled."""


@dataclass(frozen=True)
class RampResult:
    """A slow push on the full dynamics (:func:`ramp_onset`). ``f_onset`` (N): the contact
    force where the deflection starts to run away (``math.nan`` if it never did); ``t_onset``
    (s); ``rate`` (N/s) of the push; ``trace``: (t, P, f_n, |q_dot|, yaw - yaw_ref, tilt)
    samples every ``every`` steps; ``duration`` (s) simulated."""

    f_onset: float
    t_onset: float
    rate: float
    basis: str
    duration: float
    trace: tuple[tuple[float, ...], ...] = field(repr=False)


def ramp_onset(params: SimParams, *, basis: str | None = None, rate: float = 0.1,
               f_max: float = 3.0, duration: float | None = None, kick: float = 0.02,
               yaw_limit: float = 0.05, drop: float = 0.1, qd_limit: float = 0.5,
               dt: float | None = None,
               every: int = 20, start: Equilibrium | None = None) -> RampResult:
    """Push the probe into the wall slowly on the full dynamics (the UAV inner loop, the GVS
    arm, the tendon motors holding q_ref = 0 at the drive's preload) and find where the
    chain runs away.

    The velocity set-point v = rate / (m_est k_i) along -n makes the inner loop's push grow at
    ``rate`` N/s once in contact (its integrator: m_est k_i v t, plus a step m_est k_v v).
    ``kick`` (1/m): a bend_y and bend_z strain-rate pulse over the first 0.1 s seeds the
    in-plane and the lateral modes. The run has diverged when the UAV's yaw leaves its held
    reference by ``yaw_limit`` rad (the lateral mode: bend_z and yaw run away), when the
    strains move faster than ``qd_limit`` (|q_dot|, 1/(m s); a quasi-static push moves them
    at ~0.01-0.05), or when f_n falls ``drop`` (share) below its peak while the push still
    grows (the in-plane fold). The onset force is the peak of f_n (a 0.25 s running mean) up
    to then, its time ``t_onset``.
    ``duration`` (s): default long enough to reach f_max. ``start``: a static equilibrium of
    the chain (:meth:`StaticChain.solve` on the same params and basis) to start from, pushed
    already (UAV pose, strains, the integrator's push, thrust and torques at rest): a short
    ramp over the last stretch before the limit instead of the whole climb from touching.
    """
    from tdacm.actuators import ActuatedPlant  # imports the model: not at module level

    p = params.with_basis(basis) if basis else params
    if dt is not None:
        p = p.model_copy(update={"dt": dt})
    ch = StaticChain(p, "chain")
    S = ch.S
    plant = ActuatedPlant(S)
    h = p.dt
    v = rate / (ch.m_est * ch.k_i)
    ps = plant.initial(p_w_uav=tuple(ch.p0), yaw=ch._yaw_facing())  # touching, at rest
    v_cmd = v * (-ch._n)
    if start is not None:
        ps = _pushed_start(ch, ps, start, v_cmd, basis)
    T = duration if duration is not None else f_max / rate + 2.0
    n = round(T / h)
    kick_idx = list(S.strain_coords(("bend_y", "bend_z")))
    trace: list[tuple[float, ...]] = []
    f_peak, t_peak = 0.0, math.nan
    t_on, f_on = math.nan, math.nan
    window: deque[float] = deque(maxlen=max(1, round(0.25 / (every * h))))
    for k in range(n):
        t = k * h
        r = np.zeros(S.n_q)
        if t < 0.1:
            r[kick_idx] = kick / 0.1
        ps = plant.step(plant.command(ps, "strain_rate", r, h), v_cmd, 0.0, h)
        if k % every:
            continue
        sample = _ramp_sample(ch, ps.model, t)
        trace.append(sample)
        f_n, yaw_err = sample[2], sample[4]
        window.append(f_n)
        if t < _RAMP_SETTLE_S:  # the kick and the first touch settle
            continue
        f_s = sum(window) / len(window)  # the contact rings at first: judge a 0.25 s mean
        if f_s > f_peak:
            f_peak, t_peak = f_s, t
        qd = float(np.linalg.norm(ps.model.q_dot))
        if qd > qd_limit or abs(yaw_err) > yaw_limit or f_s < (1.0 - drop) * f_peak:
            t_on, f_on = t_peak, f_peak
            break
    return RampResult(float(f_on), float(t_on), rate, basis or "params", float(trace[-1][0]),
                      tuple(trace))


def _pushed_start(ch: StaticChain, ps: PlantState, start: Equilibrium, v_cmd: Array,
                  basis: str | None) -> PlantState:
    """The plant state at a static equilibrium of the chain, pushed already: its UAV pose and
    strains, the integrator carrying the push, thrust and torques at rest."""
    S, p = ch.S, ch.params
    if start.q.shape != (S.n_q,):
        raise ConfigError(f"start: expected {S.n_q} strains (basis {basis}), got "
                          f"{start.q.shape[0]}")
    # the integrator carries the push less the set-point's feed-through m k_v v: no step
    k_v = p.uav.inner_loop.vel_bandwidth
    v_int = (start.P / (ch.m_est * ch.k_i)) * (-ch._n) - (start.p - ch.p0) \
        - (k_v / ch.k_i) * v_cmd
    ctrl = np.concatenate([np.zeros(4), v_int, [ch.yaw_ref]])
    tt = kn.inner_loop(start.p, start.quat, np.zeros(6), ctrl, v_cmd, 0.0, S._ilp,
                       S._grav, S._Mu, _UAV_LOOP_DT)[:4]
    return replace(ps, model=S.state_from(ps.model, p_w_uav=start.p, quat_w_uav=start.quat,
                                          q=start.q, thrust_torque=tt, v_int=v_int),
                   l_q=S.tendon_lengths(start.q))


def _ramp_sample(ch: StaticChain, m: State, t: float) -> tuple[float, ...]:
    """One trace row: (t, P, f_n, |q_dot|, yaw - yaw_ref, tilt) of the model state ``m``."""
    f_n = float(ch.S.observe(m).f_n)
    R = kn.quat_to_R(np.array(m.quat_w_uav))
    yaw_err = math.remainder(yaw_of(R) - m.yaw_ref, math.tau)
    tilt = math.acos(min(1.0, max(-1.0, float(R[2, 2]))))
    P = ch.m_est * ch.k_i * float(np.dot(m.v_int, -ch._n))
    return (round(t, 4), P, f_n, float(np.linalg.norm(m.q_dot)), yaw_err, tilt)
