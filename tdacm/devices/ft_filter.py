"""The F/T sensor's wrench in the tip frame, and the second-order low-pass filter on it, pure.

Wrenches are ``[torque (N m); force (N)]`` (``F_ft`` in frame ``ft``, ``F_tip`` in ``tip``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tdacm.devices.rdt import Array
from tdacm.errors import ConfigError

# --------------------------------------------------------------------------------------------------
# Tip-frame wrench and low-pass filter


def wrench_ft_to_tip(coAd_tip_ft: Array, F_ft: Array) -> Array:
    """``F_tip = Ad*_{T_tip_ft} F_ft`` (6,) [m; f]: the co-adjoint of the paper's f_n = Q Ad*_{t_g_f} F_f
    (unlabelled, after eq:error_main).

    ``coAd_tip_ft`` is ``tdacm.se3.coAd(T_tip_ft)`` (6, 6), precomputed once by the caller.
    """
    return np.asarray(coAd_tip_ft, dtype=np.float64) @ np.asarray(F_ft, dtype=np.float64)


@dataclass(frozen=True)
class Biquad:
    """Second-order section ``y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x``."""

    b: tuple[float, float, float]
    a: tuple[float, float]


def butterworth_lowpass(cutoff_hz: float, rate_hz: float) -> Biquad:
    """2nd-order Butterworth low-pass by the bilinear transform with pre-warping.

    Oppenheim & Schafer, section 7.1; unit DC gain, -3 dB at ``cutoff_hz``.
    """
    if not (0 < cutoff_hz < rate_hz / 2):
        raise ConfigError(f"cutoff must be in (0, {rate_hz / 2}) Hz, got {cutoff_hz}")
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    q = 1.0 / math.sqrt(2.0)
    norm = 1.0 / (1.0 + k / q + k * k)
    b0 = k * k * norm
    return Biquad((b0, 2 * b0, b0), (2 * (k * k - 1) * norm, (1 - k / q + k * k) * norm))


def biquad_step(f: Biquad, state: Array, x: Array) -> tuple[Array, Array]:
    """One step of the transposed direct form II, per channel.

    ``state`` (2, n), ``x`` (n,) -> (new state (2, n), y (n,)). Pure: the caller keeps the state.
    """
    b0, b1, b2 = f.b
    a1, a2 = f.a
    y = b0 * x + state[0]
    s0 = b1 * x - a1 * y + state[1]
    s1 = b2 * x - a2 * y
    return np.stack((s0, s1)), y


def biquad_initial_state(f: Biquad, x0: Array) -> Array:
    """Steady-state filter state for a constant input ``x0`` (n,), so a filter starts settled."""
    b0, b1, b2 = f.b
    a1, a2 = f.a
    y = x0 * (b0 + b1 + b2) / (1 + a1 + a2)
    s1 = b2 * x0 - a2 * y
    s0 = y - b0 * x0
    return np.stack((s0, s1))
