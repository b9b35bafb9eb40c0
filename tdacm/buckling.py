"""Buckling guard: hold or retreat before the pushing chain folds (issue 16, item 5). Pure.

The pushing chain (the UAV's position and attitude hold, the tendon-held arm, the probe lever)
has a static critical contact force, the *chain limit* of :mod:`tdacm.model.envelope`. Past
it the push has no stable equilibrium: the arm folds, the UAV pitches and yaws, and the camera
loses the view (docs/envelope.md, docs/full_dynamics.md). :class:`BucklingGuard` watches what
the supervisor receives and names a trip condition, in this order of lead time:

- **reference** (``controller/reference.f_dn``): a set-point above ``reference_fraction`` of the
  limit is refused before the push builds. Active while the reference asks for it.
- **force** (``force/wrench``, the contact force f_n along the tool axis): f_n above
  ``force_fraction`` of the limit. The envelope's limit is a static fold of the converged
  basis, within about 2 % (docs/envelope.md); a ramp on the full dynamics meets the fold
  within 3 % of it, so 1.0 x is the edge itself, not a margin.
- **bending** (``arm/state.q_dot`` and the UAV's yaw rate from ``vehicle/state``, in contact):
  the mode starting to grow. Near the fold the strain rates run away while f_n still follows
  the static path (docs/envelope.md, "Validation"): the guard trips when the mean of
  ``||q_dot||`` (every strain rate, 1/(m s) or 1/s) over the last ``window_s`` exceeds
  ``strain_rate_max``, or the mean ``|yaw rate|`` exceeds ``yaw_rate_max`` (rad/s), while in
  contact. Means over a window, so that one noisy sample or a contact impact's ring does not
  trip; both thresholds are the envelope's ramp-onset criteria (below).

Every condition is a string (the reason) or None; latching, HOLD vs RETREAT and the operator's
reset are :class:`tdacm.safety.SafetySupervisor`'s. Stamps are data time (ns) and are only
differenced, never compared with a clock.

>>> g = BucklingGuard(BucklingParams(chain_limit_N=1.0))
>>> g.reference(0.85) is None, g.reference(0.95) is not None
(True, True)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from tdacm.errors import ConfigError, ShapeError

CHAIN_LIMITS_N: dict[str, float] = {"seed": 1.103, "seed_probe": 1.085, "experiment": 1.393}
"""N: each preset's chain limit, ``tdacm.model.envelope.chain_critical_load(preset)`` on the
converged basis (``CHAIN_LIMIT_BASIS``) at the sim drive's 0.5 N tendon preload, precomputed
(about 30 s of CPU each; docs/envelope/table.md). tests/safety/test_buckling.py recomputes
them."""
CHAIN_LIMIT_BASIS = "sections8"

STRAIN_RATE_MAX = 0.5
"""1/(m s): ``||q_dot||`` that means the fold has started. docs/envelope.md's ramp onset
criterion: a quasi-static push moves the strains at 0.01-0.05 1/(m s), a fold at more than
0.5."""
YAW_RATE_MAX = 0.3
"""rad/s: ``|yaw rate|`` that means the lateral mode (torsion, bend_z, yaw) has started: the
envelope's onset criterion is the yaw 0.05 rad off its reference; the yaw hold (8 rad/s) turns
that into 0.05 x 8 = 0.4 rad/s at the mode's own pace. 0.3 leaves a margin below it."""


SETPOINT_FRACTION = 0.75
"""The default pushing set-point as a fraction of the chain limit (issue 16, item 4): Test 1's
f_dn before its switch, and the top of Test 2's sinusoid, on the full dynamics and the
aircraft. Below the guard's ``reference_fraction`` (0.9), so the guard never refuses it."""


def setpoint(preset: str, fraction: float = SETPOINT_FRACTION) -> float:
    """The default pushing set-point (N) of a model preset: ``fraction`` of its chain limit."""
    if not 0.0 < fraction < 1.0:
        raise ConfigError(f"fraction: expected 0 < fraction < 1 of the chain limit, got {fraction}")
    return fraction * chain_limit(preset)


def chain_limit(preset: str) -> float:
    """The chain limit (N) of a model preset (:data:`CHAIN_LIMITS_N`)."""
    try:
        return CHAIN_LIMITS_N[preset]
    except KeyError:
        raise ConfigError(f"no chain limit for preset {preset!r}; expected one of "
                          f"{sorted(CHAIN_LIMITS_N)} (or give chain_limit_N)") from None


@dataclass(frozen=True)
class BucklingParams:
    """Thresholds of the guard (module doc). chain_limit_N (N, > 0); reference_fraction and
    force_fraction (of the limit, > 0); strain_rate_max (1/(m s)) and yaw_rate_max (rad/s),
    None: that sign off; window_s (s): the block of the rates' means, growth_windows: how
    many block means in a row must each exceed the one before; retreat_min_s (s): a buckling
    trip's retreat goes on this long even once out of contact (the UAV's velocity integrator
    holds the push, and a retreat ended at the first loss of contact was back on the wall
    0.6 s later, docs/safety.md); contact_N (N): f_n
    above which the rates count (the supervisor's contact threshold); label: where the limit
    came from (for the reasons); strain_metric: (n_q, n_q) the basis's Gram matrix
    (``tdacm.model.basis.strain_gram``), so that the bending rate is the RMS of the strain-rate
    field along the arm, sqrt(q_dot^T M q_dot), the same physical quantity on any basis (None:
    ||q_dot||, which it equals on one constant section; on the quadratic basis the raw norm
    ran 3-5 x higher and tripped on a contact's ring at 84 % of the limit)."""

    chain_limit_N: float
    reference_fraction: float = 0.9
    force_fraction: float = 1.0
    strain_rate_max: float | None = STRAIN_RATE_MAX
    yaw_rate_max: float | None = YAW_RATE_MAX
    window_s: float = 0.05
    growth_windows: int = 3
    retreat_min_s: float = 1.0
    contact_N: float = 0.5
    label: str = ""
    strain_metric: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        for name in ("chain_limit_N", "reference_fraction", "force_fraction", "window_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"buckling {name} must be finite and > 0, got {v}")
        for name in ("strain_rate_max", "yaw_rate_max"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"buckling {name} must be finite and > 0 (or None), got {v}")
        if self.growth_windows < 1:
            raise ConfigError(f"buckling growth_windows must be >= 1, got {self.growth_windows}")
        if not (math.isfinite(self.contact_N) and self.contact_N >= 0):
            raise ConfigError(f"buckling contact_N must be finite and >= 0, got {self.contact_N}")

    @classmethod
    def for_preset(cls, preset: str, **kw: object) -> BucklingParams:
        """The defaults with the chain limit of ``preset`` (:data:`CHAIN_LIMITS_N`)."""
        kw.setdefault("label", preset)
        return cls(chain_limit(preset), **kw)  # type: ignore[arg-type]

    def _of(self) -> str:
        return f"chain limit {self.chain_limit_N:.3f} N" + (f" ({self.label})" if self.label
                                                            else "")


class _Growth:
    """Means of a sampled magnitude over consecutive blocks of ``window_ns`` of data time; a
    mode *grows* when the last ``n`` block means each exceed the one before."""

    def __init__(self, window_ns: int, n: int) -> None:
        self.window_ns, self.n = window_ns, n
        self._t0: int | None = None
        self._last: int | None = None
        self._sum, self._k = 0.0, 0
        self._means: deque[float] = deque(maxlen=n + 1)

    def add(self, stamp_ns: int, x: float) -> float | None:
        """Add a sample; at the end of a block, its mean if the mode grows (else None)."""
        if self._last is not None and stamp_ns <= self._last:
            return None  # out of order or repeated: not evidence
        self._last = stamp_ns
        if self._t0 is None:
            self._t0 = stamp_ns
        self._sum += x
        self._k += 1
        if stamp_ns - self._t0 < self.window_ns:
            return None
        self._means.append(self._sum / self._k)
        self._t0, self._sum, self._k = stamp_ns, 0.0, 0
        m = list(self._means)
        if len(m) == self.n + 1 and all(b > a for a, b in pairwise(m)):
            return m[-1]
        return None

    def clear(self) -> None:
        self._t0 = self._last = None
        self._sum, self._k = 0.0, 0
        self._means.clear()


class BucklingGuard:
    """The guard's conditions from samples (module doc). One caller, not thread-safe."""

    def __init__(self, params: BucklingParams) -> None:
        self.p = params
        self._metric = (None if params.strain_metric is None
                        else np.asarray(params.strain_metric, dtype=float))
        w = round(params.window_s * 1e9)
        self._strain = _Growth(w, params.growth_windows)
        self._yaw = _Growth(w, params.growth_windows)
        self._f_n = 0.0

    @property
    def in_contact(self) -> bool:
        return self._f_n > self.p.contact_N

    def reference(self, f_dn: float) -> str | None:
        """The reason to refuse a set-point ``f_dn`` (N), or None."""
        lim = self.p.reference_fraction * self.p.chain_limit_N
        if f_dn > lim:
            return (f"buckling: reference f_dn {f_dn:.2f} N > {self.p.reference_fraction:.2f} x "
                    f"{self.p._of()}")
        return None

    def force(self, f_n: float) -> str | None:
        """A contact force ``f_n`` (N, measured): the reason if it is past the limit."""
        self._f_n = f_n
        if not self.in_contact:
            self._strain.clear()
            self._yaw.clear()
        lim = self.p.force_fraction * self.p.chain_limit_N
        if f_n > lim:
            return (f"buckling: contact force {f_n:.2f} N > {self.p.force_fraction:.2f} x "
                    f"{self.p._of()}")
        return None

    def strain_rates(self, stamp_ns: int, q_dot: Sequence[float] | np.ndarray) -> str | None:
        """``arm/state.q_dot`` at ``stamp_ns``: the reason if the bending rates run away in
        contact."""
        if self.p.strain_rate_max is None or not self.in_contact:
            return None
        qd = np.asarray(q_dot, dtype=float)
        M = self._metric
        if M is None:
            rate = float(np.linalg.norm(qd))
        elif qd.shape != (M.shape[0],):
            raise ShapeError(f"arm/state.q_dot: expected {M.shape[0]} strain rates (the "
                             f"guard's basis), got {qd.size}")
        else:
            rate = math.sqrt(max(0.0, float(qd @ M @ qd)))
        m = self._strain.add(stamp_ns, rate)
        if m is not None and m > self.p.strain_rate_max:
            return (f"buckling: strain rates {m:.2f} 1/(m s) > {self.p.strain_rate_max:.2f}, "
                    f"growing over {self.p.growth_windows} x {self.p.window_s * 1e3:.0f} ms in "
                    f"contact at {self._f_n:.2f} N ({self.p._of()})")
        return None

    def yaw_rate(self, stamp_ns: int, r: float) -> str | None:
        """The UAV's yaw rate (rad/s, about world z) at ``stamp_ns``: the reason if the lateral
        mode grows in contact."""
        if self.p.yaw_rate_max is None or not self.in_contact:
            return None
        m = self._yaw.add(stamp_ns, abs(float(r)))
        if m is not None and m > self.p.yaw_rate_max:
            return (f"buckling: yaw rate {m:.2f} rad/s > {self.p.yaw_rate_max:.2f}, growing "
                    f"over {self.p.growth_windows} x {self.p.window_s * 1e3:.0f} ms in contact "
                    f"at {self._f_n:.2f} N ({self.p._of()})")
        return None
