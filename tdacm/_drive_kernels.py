"""Compiled step of the actuated plant (:class:`tdacm.actuators.ActuatedPlant`): the tendon
tensions from the motors and the arm, the coupled model's step under them, the motors' step,
the new tendon path lengths; and the STRAIN_RATE setpoints of :func:`tdacm.actuators.command`.

The same float operations in the same order as the Python and numpy code of
:mod:`tdacm.actuators` they replace (Python's ``min``/``max``, numpy's ``maximum`` and ``clip``
written out with their comparisons), bit for bit the same states
(tests/model/test_step_golden.py). Plain numba functions on float64 arrays (``cache=True``).

``dp``, the drive's parameters: [spool radius m, tendon stiffness N/m, tendon damping N s/m,
pos_gain, vel_gain, vel_integrator_gain, vel_limit, torque_limit, inertia, pos_min, pos_max,
pos_margin, coulomb_friction, viscous_friction, the POSITION_LIMIT_VIOLATION bit]
(:class:`tdacm.devices.odrive.AxisParams` units: rev, N m).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm.devices.odrive import TWO_PI
from tdacm.model._step_kernels import step_into, unpack_consts
from tdacm.model._terms_kernels import tendon_terms

jit = njit(cache=True)


@jit
def _pymax(a: float, b: float) -> float:
    """Python's max(a, b): a unless b > a."""
    return b if b > a else a


@jit
def _pymin(a: float, b: float) -> float:
    """Python's min(a, b): a unless b < a."""
    return b if b < a else a


@jit
def _npclip(x: float, lo: float, hi: float) -> float:
    """numpy's clip of a float: min(max(x, lo), hi) with its NaN passing through."""
    if not (math.isnan(x) or x > lo):
        x = lo
    if not (math.isnan(x) or x < hi):
        x = hi
    return x


@jit
def _motors(axes, err, setpoint, torque_mode, tension, dp, dt, out, o):
    """:func:`tdacm.actuators.drive_step` on the axes (3, n_t) [pos; vel; vel_integrator] and
    error bits ``err`` (n_t,) into out[o:]: pos, vel, vel_integrator, torque, error (n_t each)."""
    nt = axes.shape[1]
    r = dp[0]
    rev_per_m = TWO_PI * r
    two_pi_inertia = dp[8] * TWO_PI
    dv_coulomb = dp[12] / two_pi_inertia * dt
    lo, hi = dp[9] - dp[11], dp[10] + dp[11]
    tl, vl = dp[7], dp[6]
    for i in range(nt):
        pos, vel, integ0 = axes[0, i], axes[1, i], axes[2, i]
        ei = int(err[i])
        if ei != 0:
            torque = 0.0
            integ = 0.0
        else:
            if torque_mode:
                torque, integ = setpoint[i] * r, 0.0
            else:
                pos_sp = _pymin(_pymax(setpoint[i] / rev_per_m, dp[9]), dp[10])
                vel_des = _pymin(_pymax(0.0 + dp[3] * (pos_sp - pos), -vl), vl)
                v_err = vel_des - vel
                torque = 0.0 + dp[4] * v_err + integ0
                integ = integ0 + dp[5] * v_err * dt
            saturated = _pymin(_pymax(torque, -tl), tl)
            if saturated != torque:  # anti-windup, as ODrive
                integ *= 0.99
            torque = saturated
        load = _pymax(0.0, tension[i]) * r
        vel = vel + (torque - load - dp[13] * vel) / two_pi_inertia * dt
        vel = 0.0 if abs(vel) <= dv_coulomb else vel - math.copysign(dv_coulomb, vel)
        pos = pos + vel * dt
        e = ei if lo <= pos <= hi else ei | int(dp[14])
        out[o + i] = pos
        out[o + nt + i] = vel
        out[o + 2 * nt + i] = integ
        out[o + 3 * nt + i] = torque
        out[o + 4 * nt + i] = e


@jit
def plant_step(x, axes, err, setpoint, torque_mode, l_q, l_q_dot, dp, v_cmd, r_cmd, dt, theta,
               fixed_base, uav_on, c, ofs, dims):
    """One step of the actuated plant from the model's packed state ``x``
    (tdacm.model._step_kernels), the axes (3, n_t) [pos rev; vel rev/s; vel_integrator N m],
    their error bits ``err`` (n_t,) (as floats), the setpoints (n_t,) m or N, the path lengths
    ``l_q`` (n_t,) m and their rates ``l_q_dot`` m/s. Returns (out, ok): out = [the next packed
    state (21 + 2 n_q) | pos, vel, vel_integrator, torque, error (n_t each) | tension N,
    elongation m, path length m, its rate m/s (n_t each)]; ok as step_into's. The model's
    constants: c, ofs, dims of :func:`tdacm.model._step_kernels.unpack_consts`."""
    (ilp, g_us, xi_star, H, BZ, Bn, w, Ma, Mp, Mu, K, D, td, k_t, l0, grav, r_c, wall_o,
     wall_n, wall) = unpack_consts(c, ofs, dims)
    nt = l_q.shape[0]
    m = x.shape[0]
    out = np.empty(m + 9 * nt)
    T = out[m + 5 * nt:m + 6 * nt]
    e = out[m + 6 * nt:m + 7 * nt]
    r = dp[0]
    for i in range(nt):  # tdacm.actuators.tendon_tension
        pull = TWO_PI * r * axes[0, i]
        pull_rate = TWO_PI * r * axes[1, i]
        e[i] = pull - (l0[i] - l_q[i])
        val = dp[1] * e[i] + dp[2] * (pull_rate + l_q_dot[i])
        T[i] = 0.0 if (val <= 0.0 or e[i] <= 0.0) else val  # np.maximum(0, val); slack: 0
    ok = step_into(x, out[:m], v_cmd, r_cmd, T, np.zeros(nt), False, np.zeros(6), dt, theta,
                   fixed_base, uav_on, ilp, g_us, xi_star, H, BZ, Bn, w, Ma, Mp, Mu, K, D, td,
                   k_t, l0, grav, r_c, wall_o, wall_n, wall)
    _motors(axes, err, setpoint, torque_mode, T, dp, dt, out, m)
    na = (m - 21) // 2
    lens, _ = tendon_terms(out[13:13 + na], xi_star, Bn, w, td)
    for i in range(nt):
        out[m + 7 * nt + i] = lens[i]
        out[m + 8 * nt + i] = (lens[i] - l_q[i]) / dt
    return out, ok


@jit
def strain_rate_setpoints(q_ref, v, max_rate, dt, pre, offset, l0, pull_min, pull_max, xi_star,
                          Bn, w, td):
    """STRAIN_RATE of :func:`tdacm.actuators.command`: [q_ref + clip(v) dt (n_q) | the spool
    setpoints clip(l0 - l(q_ref) + pre + offset) (n_t)]."""
    na = q_ref.shape[0]
    nt = l0.shape[0]
    out = np.empty(na + nt)
    q = out[:na]
    for i in range(na):
        q[i] = q_ref[i] + _npclip(v[i], -max_rate, max_rate) * dt
    lens, _ = tendon_terms(q, xi_star, Bn, w, td)
    for i in range(nt):
        out[na + i] = _npclip(l0[i] - lens[i] + pre + offset[i], pull_min, pull_max)
    return out
