"""Tendon zero and pretension: the slack-to-taut knee of a slow wind, and ``tendons.yaml``.

A tendon wound slowly from slack carries no tension (only the drive's friction shows in the
motor torque) until it goes taut, then a tension that grows with the pull, the spring of cable
and arm in series. The knee is the tendon's zero: the motor position at which it is just taut
with the arm straight (``TendonsSettings.zero_rev``). Model, a continuous hinge ("broken-stick")
regression (Muggeo 2003, "Estimating regression models with unknown break-points", eq. 1)::

    T(x) = a + b max(0, x - x0)          x: tendon pull (m, pull > 0), T: tension (N)

``a`` the slack level (N), ``b`` the taut stiffness (N/m), ``x0`` the knee (m). For a fixed
``x0`` the model is linear in ``(a, b)``; ``x0`` is found by a scan over the samples, then a
bounded scalar minimisation of the sum of squares (``scipy.optimize.minimize_scalar``) inside
the best scan interval. A wind that never goes taut (no rise above the noise) or that is taut
from its first sample (a straight line fits as well as the hinge) has no knee:
:class:`CalibrationError`.

The straightness check compares the tip pose from mocap with the straight arm: for an arm
along ``arm_base`` x (``SimParams``: "arm along arm_base x") of length ``L``, the straight tip
is at ``(L, 0, 0)`` in the base frame with the base's orientation.

Nothing here reads files, the clock or the bus (``services/cli/calibrate_tendons.py`` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from tdacm.errors import CalibrationError, ConfigError, ShapeError

Array = NDArray[np.float64]

MIN_SAMPLES = 20
"""Samples a wind needs at the least (a few on each side of the knee and slack)."""
MIN_SIDE = 5
"""Samples needed on each side of the knee."""
MIN_RISE_N = 0.5
"""N: the least tension rise past the knee that counts as taut (with :data:`RISE_SIGMAS`)."""
RISE_SIGMAS = 8.0
"""The rise must also exceed this many residual standard deviations (noise)."""
KNEE_GAIN = 4.0
"""A knee must cut the sum of squares of a straight-line fit by this factor at least."""


@dataclass(frozen=True)
class Knee:
    """The hinge fit of one wind: ``x0`` knee pull (m), ``slack_N`` tension level while slack
    (N, the drive's friction), ``stiffness_N_per_m`` taut slope, ``rms_N`` residual RMS,
    ``rise_N`` tension rise from the knee to the last sample, ``n_slack``/``n_taut`` samples
    either side."""

    x0: float
    slack_N: float
    stiffness_N_per_m: float
    rms_N: float
    rise_N: float
    n_slack: int
    n_taut: int


def _hinge_sse(x: Array, T: Array, x0: float) -> tuple[float, float, float]:
    """(sse, a, b) of the least-squares ``a + b max(0, x - x0)`` at a fixed knee."""
    A = np.column_stack([np.ones_like(x), np.maximum(0.0, x - x0)])
    coef, *_ = np.linalg.lstsq(A, T, rcond=None)
    r = T - A @ coef
    return float(r @ r), float(coef[0]), float(coef[1])


def find_knee(pull_m: ArrayLike, tension_N: ArrayLike, min_rise_N: float = MIN_RISE_N) -> Knee:
    """The slack-to-taut knee of a wind: samples (pull m, tension N) in any order.

    Raises :class:`CalibrationError` when the samples cannot show a knee: too few or
    non-finite, no rise above ``max(min_rise_N, RISE_SIGMAS * rms)`` (the tendon stayed slack
    within the travel), or taut from the start (no slack samples below the knee; a straight
    line fits as well).
    """
    x = np.asarray(pull_m, dtype=np.float64).reshape(-1)
    T = np.asarray(tension_N, dtype=np.float64).reshape(-1)
    if x.shape != T.shape:
        raise ShapeError(f"find_knee: {x.size} pulls and {T.size} tensions")
    if x.size < MIN_SAMPLES or not (np.all(np.isfinite(x)) and np.all(np.isfinite(T))):
        raise CalibrationError(f"tendon knee: expected at least {MIN_SAMPLES} finite samples, "
                               f"got {x.size}")
    order = np.argsort(x, kind="stable")
    x, T = x[order], T[order]
    if x[-1] - x[0] <= 0.0:
        raise CalibrationError("tendon knee: the wind did not move the spool")
    cands = x[MIN_SIDE:x.size - MIN_SIDE + 1]
    sse = [_hinge_sse(x, T, float(c))[0] for c in cands]
    k = int(np.argmin(sse))
    lo, hi = float(cands[max(k - 1, 0)]), float(cands[min(k + 1, len(cands) - 1)])
    res = minimize_scalar(lambda c: _hinge_sse(x, T, c)[0], bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-9 * max(1.0, float(x[-1] - x[0]))})
    x0 = float(res.x) if res.fun <= sse[k] else float(cands[k])
    s_h, a, b = _hinge_sse(x, T, x0)
    n = x.size
    rms = math.sqrt(s_h / n)
    rise = b * float(x[-1] - x0)
    need = max(min_rise_N, RISE_SIGMAS * rms)
    if not rise >= need:
        raise CalibrationError(
            f"no slack-to-taut knee: the tension rose {rise:.3g} N over {1e3 * (x[-1] - x[0]):.1f}"
            f" mm of wind, expected at least {need:.3g} N; the tendon stayed slack within the "
            f"travel (wind further) or the torque estimate is too noisy")
    line = np.polyfit(x, T, 1)
    s_l = float(np.sum((T - np.polyval(line, x)) ** 2))
    n_slack = int(np.sum(x < x0))
    if n_slack < MIN_SIDE or s_l < KNEE_GAIN * s_h:
        raise CalibrationError(
            f"no slack-to-taut knee: the tension rises from the first sample ({n_slack} slack "
            f"samples, a straight line fits within {s_l / max(s_h, 1e-300):.2g}x the hinge): "
            f"the tendon was taut when the wind began; pay out more before it (--backoff-m)")
    return Knee(x0=x0, slack_N=a, stiffness_N_per_m=b, rms_N=rms, rise_N=rise,
                n_slack=n_slack, n_taut=n - n_slack)


def straightness(T_base_tip: ArrayLike, length_m: float) -> tuple[float, float]:
    """(bend_deg, offset_m) of the tip pose ``T_base_tip`` (4, 4) from the straight arm: the
    rotation angle of ``R_base_tip`` (deg) and the distance of the tip from ``(L, 0, 0)`` (m)."""
    T = np.asarray(T_base_tip, dtype=np.float64)
    if T.shape != (4, 4):
        raise ShapeError(f"straightness: expected a (4, 4) T_base_tip, got {T.shape}")
    c = (float(np.trace(T[:3, :3])) - 1.0) / 2.0
    bend = math.degrees(math.acos(min(1.0, max(-1.0, c))))
    offset = float(np.linalg.norm(T[:3, 3] - np.array([length_m, 0.0, 0.0])))
    return bend, offset


@dataclass(frozen=True)
class TendonCalibration:
    """``tendons.yaml``: per motor (``node_ids`` order) ``zero_rev`` (rev, the knee: just taut,
    arm straight), ``direction`` (+1 if positive turns pull), ``spool_radius`` (m), the
    ``pretension_N`` it was set to, the pull there ``pretension_pull_m`` (m from the zero) and
    the taut ``stiffness_N_per_m``."""

    node_ids: tuple[int, ...]
    zero_rev: tuple[float, ...]
    direction: tuple[int, ...]
    spool_radius: float
    pretension_N: float
    pretension_pull_m: tuple[float, ...]
    stiffness_N_per_m: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.node_ids)
        for name in ("zero_rev", "direction", "pretension_pull_m", "stiffness_N_per_m"):
            v = getattr(self, name)
            if len(v) != n:
                raise ConfigError(f"tendon calibration: {name} has {len(v)} values for {n} "
                                  f"motors")
            if not all(math.isfinite(float(e)) for e in v):
                raise ConfigError(f"tendon calibration: {name} must be finite, got {list(v)}")
        if any(d not in (-1, 1) for d in self.direction):
            raise ConfigError(f"tendon calibration: direction must be +-1, got "
                              f"{list(self.direction)}")
        if not self.spool_radius > 0.0 or not self.pretension_N >= 0.0:
            raise ConfigError(f"tendon calibration: expected spool_radius > 0 and pretension_N "
                              f">= 0, got {self.spool_radius}, {self.pretension_N}")


_KEYS = ("node_ids", "zero_rev", "direction", "spool_radius", "pretension_N",
         "pretension_pull_m", "stiffness_N_per_m")


def to_yaml(cal: TendonCalibration) -> str:
    """``tendons.yaml`` text (one key per line; comments give units)."""
    def flt(v: tuple[float, ...]) -> str:
        return "[" + ", ".join(repr(float(e)) for e in v) + "]"

    return (
        "# tendon zero and pretension (tdacm calibrate tendons), motors in node_ids order;\n"
        "# the tendons service reads it as its calibration_file\n"
        f"node_ids: {list(cal.node_ids)}\n"
        f"zero_rev: {flt(cal.zero_rev)}      # rev: just taut, arm straight\n"
        f"direction: {list(cal.direction)}\n"
        f"spool_radius: {float(cal.spool_radius)!r}      # m\n"
        f"pretension_N: {float(cal.pretension_N)!r}\n"
        f"pretension_pull_m: {flt(cal.pretension_pull_m)}      # m from the zero\n"
        f"stiffness_N_per_m: {flt(cal.stiffness_N_per_m)}      # taut slope\n"
    )


def from_yaml(text: str) -> TendonCalibration:
    """Parse ``tendons.yaml`` written by :func:`to_yaml` (ConfigError on a bad file)."""
    try:
        d: Any = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"tendon calibration YAML: {e}") from None
    if not isinstance(d, dict):
        raise ConfigError(f"tendon calibration: expected a mapping, got {type(d).__name__}")
    missing, unknown = set(_KEYS) - set(d), set(d) - set(_KEYS)
    if missing or unknown:
        raise ConfigError(f"tendon calibration: missing keys {sorted(missing)}, unknown keys "
                          f"{sorted(unknown)}")
    try:
        return TendonCalibration(
            node_ids=tuple(int(v) for v in d["node_ids"]),
            zero_rev=tuple(float(v) for v in d["zero_rev"]),
            direction=tuple(int(v) for v in d["direction"]),
            spool_radius=float(d["spool_radius"]), pretension_N=float(d["pretension_N"]),
            pretension_pull_m=tuple(float(v) for v in d["pretension_pull_m"]),
            stiffness_N_per_m=tuple(float(v) for v in d["stiffness_N_per_m"]))
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"tendon calibration: {e}") from None
