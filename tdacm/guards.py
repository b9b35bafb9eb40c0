"""Input guards: stuck-at detection of a sensor stream. Pure, deterministic, no clock.

A sensor that is *stuck* keeps its transport alive (the sequence advances, the stamps move on,
nothing is stale) while its values no longer follow the world: a driver that re-sends its last
buffer, an amplifier that saturated at a rail, an ADC that stopped converting, a camera that
re-delivers one frame. The staleness and sequence checks cannot see it; only the values can.

:class:`StuckDetector` watches one stream of fixed-size samples and calls it stuck when, while
the sample sequence number advances:

- **exact hold**: ``exact_samples`` consecutive samples are bit-identical to the one before
  (any noisy sensor, and the sim's noisy F/T, never repeats a float reading exactly), or
  within ``hold_tol`` of it (a filtered stream: the vision service's alpha-beta tracker
  converges geometrically onto a repeated frame's lines and never quite repeats them); or
- **noise floor**: over a block of ``window`` samples, the standard deviation of *every*
  component is below its ``noise_floor`` (a live sensor shows its own noise on every channel;
  a held value, or one that only moves by quantisation steps, does not). ``noise_floor`` is in
  the samples' units, per component; ``None`` turns this check off (feature streams, where a
  still camera legitimately gives near-constant values).

Samples whose sequence number does not advance are ignored: a duplicate is not evidence of a
stuck sensor (the runtime counts it elsewhere). The verdict of the noise-floor check is taken
once per full block (blocks do not overlap), so a stuck stream is seen within two blocks and
the cost is one ``std`` per block, not per sample.

>>> import numpy as np
>>> d = StuckDetector(StuckParams(exact_samples=3, window=4, noise_floor=None), 2)
>>> [d.update(k, np.array([1.0, 2.0])) is not None for k in range(1, 6)]
[False, False, False, True, True]
>>> d.update(6, np.array([1.0, 2.5])) is None    # it moved: no longer stuck
True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tdacm.errors import ConfigError, ShapeError


@dataclass(frozen=True)
class StuckParams:
    """Thresholds of one stream's stuck-at check.

    exact_samples: consecutive bit-identical samples (after the first) that mean stuck (0: off);
    hold_tol: a sample within this of the one before (every component, samples' units) counts
    as identical (0: bit-identical only);
    window: samples per noise-floor block; noise_floor: per-component std (samples' units)
    below which a block means stuck, one value for all components or one per component
    (None: off).
    """

    exact_samples: int = 20
    window: int = 100
    noise_floor: float | tuple[float, ...] | None = None
    hold_tol: float = 0.0

    def __post_init__(self) -> None:
        if self.exact_samples < 0:
            raise ConfigError(f"exact_samples must be >= 0, got {self.exact_samples}")
        if not (np.isfinite(self.hold_tol) and self.hold_tol >= 0):
            raise ConfigError(f"hold_tol must be finite and >= 0, got {self.hold_tol}")
        if self.window < 2:
            raise ConfigError(f"window must hold at least 2 samples, got {self.window}")
        if self.noise_floor is not None:
            floor = np.atleast_1d(np.asarray(self.noise_floor, dtype=float))
            if not (np.all(np.isfinite(floor)) and np.all(floor >= 0)):
                raise ConfigError(f"noise_floor must be finite and >= 0, got {self.noise_floor}")


class StuckDetector:
    """Stuck-at check of one stream of ``n`` values per sample (module doc). One caller."""

    def __init__(self, params: StuckParams, n: int) -> None:
        self.p = params
        self.n = n
        self._floor: np.ndarray | None = None
        if params.noise_floor is not None:
            floor = np.atleast_1d(np.asarray(params.noise_floor, dtype=float))
            if floor.size == 1:
                floor = np.full(n, float(floor[0]))
            if floor.shape != (n,):
                raise ShapeError(f"noise_floor: expected 1 or {n} values, got {floor.size}")
            self._floor = floor
        self._last: np.ndarray | None = None
        self._last_list: list[float] = []
        self._last_seq: int | None = None
        self._same = 0  # consecutive samples equal to the one before
        self._block = np.empty((params.window, n))
        self._fill = 0
        self._flat_block = False  # the last full block was under the noise floor
        self._first_seq_held: int | None = None
        self._last_std = np.zeros(n)

    def update(self, seq: int, values: Sequence[float] | np.ndarray) -> str | None:
        """Feed one sample (``seq``: the publisher's sequence number); the reason it is stuck,
        or None. Raises ShapeError on a sample of the wrong size."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (self.n,):
            raise ShapeError(f"expected {self.n} values per sample, got {v.size}")
        if self._last_seq is not None and seq <= self._last_seq:
            return self.reason()  # no progress: no new evidence either way
        vl = v.tolist()   # new float objects: == is numpy's (a NaN equals nothing)
        if self._last is not None and (vl == self._last_list or (
                self.p.hold_tol > 0 and float(np.max(np.abs(v - self._last))) <= self.p.hold_tol)):
            self._same += 1
            if self._first_seq_held is None:
                self._first_seq_held = self._last_seq
        else:
            self._same = 0
            self._first_seq_held = None
        self._last, self._last_list, self._last_seq = v, vl, seq
        if self._floor is not None:
            self._block[self._fill] = v
            self._fill += 1
            if self._fill == self.p.window:
                std = self._block.std(axis=0)
                self._flat_block = bool(np.all(std < self._floor))
                self._last_std = std
                self._fill = 0
        return self.reason()

    def reason(self) -> str | None:
        """Why the stream is stuck now, or None."""
        if self.p.exact_samples and self._same >= self.p.exact_samples:
            how = "exactly" if self.p.hold_tol == 0 else f"within {self.p.hold_tol:g}"
            return (f"held {how} at {np.round(np.asarray(self._last), 6).tolist()} for "
                    f"{self._same + 1} samples while seq advanced {self._first_seq_held} -> "
                    f"{self._last_seq}")
        if self._flat_block:
            return (f"std {np.format_float_scientific(float(np.max(self._last_std)), 2)} "
                    f"below the noise floor over {self.p.window} samples "
                    f"(up to seq {self._last_seq})")
        return None

    @property
    def stuck(self) -> bool:
        return self.reason() is not None
