"""Tracking metrics of the paper's comparison (tab:comparison), with explicit conventions.

Two conventions are computed for every error signal, because the paper does not say which it
used and its table is not self-consistent as time integrals (see docs/control.md):

- ``time``: integrals over the run, by the trapezoid rule on the sample times t (s):
  RMSE = sqrt(1/T int x^2 dt), STD = sqrt(1/T int (x - xbar)^2 dt) with xbar = 1/T int x dt,
  IAE = int |x| dt, ITAE = int t |x| dt (units: x s, x s^2).
- ``samples``: sums over the K samples: RMSE = sqrt(mean x_k^2), STD = sample standard deviation
  with ddof = 1, IAE = sum |x_k|, ITAE = sum t_k |x_k| (t_k in s; units x, x s).

For the vector image error both the norm ``||e_s||`` and the element-wise form (all entries
pooled, sums over elements too) are given. Everything here is pure numpy over arrays, so the
same functions score in-process runs and logged runs (``sim/truth`` + ``controller/status``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import ShapeError

Array = NDArray[np.float64]
Convention = Literal["time", "samples"]


@dataclass(frozen=True)
class ErrorMetrics:
    """RMSE, STD, IAE and ITAE of one signal under one convention (units in the module doc)."""

    RMSE: float
    STD: float
    IAE: float
    ITAE: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _check(t: ArrayLike, x: ArrayLike) -> tuple[Array, Array]:
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    if tt.ndim != 1 or tt.size < 2:
        raise ShapeError(f"expected t of shape (K,) with K >= 2, got {tt.shape}")
    if xx.shape[0] != tt.size:
        raise ShapeError(f"expected x with {tt.size} samples along axis 0, got {xx.shape}")
    if np.any(np.diff(tt) <= 0.0):
        raise ShapeError("expected strictly increasing sample times")
    return tt, xx


def _trapz(t: Array, y: Array) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def scalar_metrics(t: ArrayLike, x: ArrayLike, convention: Convention) -> ErrorMetrics:
    """Metrics of a scalar error x (K,) sampled at t (K,) s, under ``convention``.

    NaN samples (e.g. no features seen) are dropped.
    """
    tt, xx = _check(t, x)
    if xx.ndim != 1:
        raise ShapeError(f"expected a scalar signal (K,), got {xx.shape}")
    ok = np.isfinite(xx)
    tt, xx = tt[ok], xx[ok]
    if tt.size < 2:
        raise ShapeError("fewer than 2 finite samples")
    if convention == "time":
        T = float(tt[-1] - tt[0])
        mean = _trapz(tt, xx) / T
        return ErrorMetrics(
            RMSE=float(np.sqrt(_trapz(tt, xx**2) / T)),
            STD=float(np.sqrt(max(_trapz(tt, (xx - mean) ** 2) / T, 0.0))),
            IAE=_trapz(tt, np.abs(xx)),
            ITAE=_trapz(tt, (tt - tt[0]) * np.abs(xx)),
        )
    if convention == "samples":
        return ErrorMetrics(
            RMSE=float(np.sqrt(np.mean(xx**2))),
            STD=float(np.std(xx, ddof=1)),
            IAE=float(np.sum(np.abs(xx))),
            ITAE=float(np.sum((tt - tt[0]) * np.abs(xx))),
        )
    raise ShapeError(f"convention must be 'time' or 'samples', got {convention!r}")


def elementwise_metrics(t: ArrayLike, E: ArrayLike, convention: Convention) -> ErrorMetrics:
    """Metrics of a vector error E (K, n) with all n entries pooled (sums over entries).

    RMSE = sqrt(mean over samples and entries), STD over the pooled entries, IAE and ITAE sum
    |e_i| over entries. NaN entries (missing lines) are dropped.
    """
    tt, EE = _check(t, E)
    if EE.ndim != 2:
        raise ShapeError(f"expected (K, n), got {EE.shape}")
    ok = np.isfinite(EE)
    absum = np.where(ok, np.abs(EE), 0.0).sum(axis=1)
    sq = np.where(ok, EE**2, 0.0).sum(axis=1)
    cnt = ok.sum(axis=1).astype(float)
    pooled = EE[ok]
    if convention == "time":
        T = float(tt[-1] - tt[0])
        n_mean = _trapz(tt, cnt) / T
        rmse = np.sqrt(_trapz(tt, sq) / T / n_mean)
        mean = _trapz(tt, np.where(ok, EE, 0.0).sum(axis=1)) / T / n_mean
        var = _trapz(tt, np.where(ok, (EE - mean) ** 2, 0.0).sum(axis=1)) / T / n_mean
        return ErrorMetrics(
            RMSE=float(rmse), STD=float(np.sqrt(max(var, 0.0))), IAE=_trapz(tt, absum),
            ITAE=_trapz(tt, (tt - tt[0]) * absum),
        )
    if convention == "samples":
        return ErrorMetrics(
            RMSE=float(np.sqrt(np.mean(pooled**2))),
            STD=float(np.std(pooled, ddof=1)),
            IAE=float(np.sum(absum)),
            ITAE=float(np.sum((tt - tt[0]) * absum)),
        )
    raise ShapeError(f"convention must be 'time' or 'samples', got {convention!r}")


def all_error_metrics(t: ArrayLike, E_s: ArrayLike, e_f: ArrayLike) -> dict[str, dict[str, dict]]:
    """Every convention at once: {'vision_norm'|'vision_elementwise'|'force': {conv: metrics}}.

    E_s: (K, 2N) image error (NaN where a line is missing); e_f: (K,) N.
    """
    E = np.asarray(E_s, dtype=float)
    with np.errstate(invalid="ignore"):
        norm = np.sqrt(np.nansum(E**2, axis=1))
    norm = np.where(np.all(np.isnan(E), axis=1), np.nan, norm)
    out: dict[str, dict[str, dict]] = {"vision_norm": {}, "vision_elementwise": {}, "force": {}}
    for conv in ("time", "samples"):
        out["vision_norm"][conv] = scalar_metrics(t, norm, conv).as_dict()
        out["vision_elementwise"][conv] = elementwise_metrics(t, E, conv).as_dict()
        out["force"][conv] = scalar_metrics(t, e_f, conv).as_dict()
    return out


def peak_contact_force(f_n: ArrayLike) -> float:
    """Largest normal force (N) of the run."""
    return float(np.nanmax(np.asarray(f_n, dtype=float)))


def first_contact_time(t: ArrayLike, f_n: ArrayLike, threshold: float = 0.0) -> float | None:
    """Time (s, relative to t[0]) of the first sample with f_n > threshold; None if never."""
    tt, ff = _check(t, f_n)
    idx = np.flatnonzero(ff > threshold)
    return None if idx.size == 0 else float(tt[idx[0]] - tt[0])


def impact_peak_force(t: ArrayLike, f_n: ArrayLike, window: float = 0.3) -> float | None:
    """Peak f_n (N) within ``window`` s after first contact (the first-impact peak)."""
    tt, ff = _check(t, f_n)
    t0 = first_contact_time(tt, ff)
    if t0 is None:
        return None
    sel = (tt - tt[0] >= t0) & (tt - tt[0] <= t0 + window)
    return float(np.max(ff[sel]))


def settling_time(t: ArrayLike, err: ArrayLike, band: float) -> float | None:
    """Time (s, from t[0]) after which |err| stays within ``band``; None if it never settles."""
    tt, ee = _check(t, err)
    out = ~(np.abs(ee) <= band)
    if not out.any():
        return 0.0
    last = int(np.flatnonzero(out)[-1])
    return None if last == tt.size - 1 else float(tt[last + 1] - tt[0])


def control_effort(t: ArrayLike, u: ArrayLike) -> dict[str, float]:
    """Effort of a command u (K, n): int ||u||^2 dt, sum ||u_k||^2, and max ||u_k||."""
    tt, uu = _check(t, u)
    n2 = np.sum(np.atleast_2d(uu.T).T ** 2, axis=1) if uu.ndim == 2 else uu**2
    return {
        "int_sq_time": _trapz(tt, n2),
        "sum_sq_samples": float(np.sum(n2)),
        "max_norm": float(np.sqrt(np.max(n2))),
    }


def window(t: ArrayLike, t0: float, t1: float) -> NDArray[np.bool_]:
    """Boolean mask of samples with t0 <= t < t1."""
    tt = np.asarray(t, dtype=float)
    return (tt >= t0) & (tt < t1)


def paper_relations(m: ErrorMetrics, duration: float) -> dict[str, bool]:
    """Relations any time-integral set over ``duration`` s must satisfy (by Cauchy-Schwarz):
    IAE <= T RMSE, ITAE <= T IAE, and STD <= RMSE (ddof 0)."""
    tol = 1.0 + 1e-9
    iae_bound, itae_bound, std_bound = duration * m.RMSE * tol, duration * m.IAE * tol, m.RMSE * tol
    return {
        "IAE<=T*RMSE": bool(iae_bound >= m.IAE),
        "ITAE<=T*IAE": bool(itae_bound >= m.ITAE),
        "STD<=RMSE": bool(std_bound >= m.STD),
    }


def impact_overshoot(t: ArrayLike, f_n: ArrayLike, f_dn: ArrayLike, window: float = 0.3
                     ) -> float | None:
    """max(f_n - f_dn) (N) within ``window`` s after first contact; None if never in contact."""
    tt, ff = _check(t, f_n)
    fd = np.asarray(f_dn, dtype=float)
    t0 = first_contact_time(tt, ff)
    if t0 is None:
        return None
    sel = (tt - tt[0] >= t0) & (tt - tt[0] <= t0 + window)
    return float(np.max(ff[sel] - fd[sel]))


def test1_metrics(t: ArrayLike, E_s: ArrayLike, f_n: ArrayLike, f_dn: ArrayLike,
                  t_switch: float = 17.0, window_s: float = 2.0) -> dict[str, float | None]:
    """Test 1's acceptance numbers from arrays (in-process runs, or a distributed run's
    ``sim/truth`` f_n and ``controller/status`` e_s resampled on one time base t (s)):
    mean ||e_s|| and mean f_n over the ``window_s`` before the switch and before the end,
    their relative force errors, the first-impact peak and RMSEs (time convention)."""
    tt = np.asarray(t, dtype=float)
    E = np.asarray(E_s, dtype=float)
    ff, fd = np.asarray(f_n, dtype=float), np.asarray(f_dn, dtype=float)
    with np.errstate(invalid="ignore"):
        n = np.sqrt(np.nansum(E**2, axis=1))
    out: dict[str, float | None] = {}
    for tag, (a, b) in {"before": (t_switch - window_s, t_switch),
                        "after": (tt[-1] - window_s, tt[-1] + 1e-9)}.items():
        w = window(tt, a, b)
        out[f"e_s_norm_{tag}"] = float(np.mean(n[w]))
        out[f"f_n_{tag}_N"] = float(np.mean(ff[w]))
        out[f"force_rel_error_{tag}"] = float(abs(np.mean(ff[w]) - np.mean(fd[w])) / np.mean(fd[w]))
    out["impact_peak_N"] = impact_peak_force(tt, ff)
    out["vision_rmse_time"] = scalar_metrics(tt, n, "time").RMSE
    out["force_rmse_time_N"] = scalar_metrics(tt, fd - ff, "time").RMSE
    return out
