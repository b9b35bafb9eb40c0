"""Output pacing: publish a stream at most at a given rate, on its own stamps.

The force loop steps on every wrench (0.5-1 kHz) but its consumers take commands at their own
rates: a MAVLink setpoint stream of 20-100 Hz, CAN setpoints of at most 500 Hz per motor, a
status log. Publishing every step costs each hop (encode, router, decode, record) for samples
the consumer drops. A pacer keeps the schedule on the stream's stamps (deterministic, sim time or
wall time alike) and never holds back a change of kind (a mode switch, a hold): the supervisor's
safe command goes out on the step it is computed.
"""

from __future__ import annotations

from collections.abc import Hashable

from tdacm.errors import ConfigError


class Pacer:
    """Decides which samples of one stream to publish.

    ``rate_hz``: at most this many samples per second of stamp time (0: every sample). The
    schedule advances by whole periods, so inputs that do not divide the period still give the
    rate on average (2 ms wrenches paced to 200 Hz: 0, 6, 10, 16, 20 ms, ...).
    """

    def __init__(self, rate_hz: float = 0.0) -> None:
        if not rate_hz >= 0.0:
            raise ConfigError(f"rate_hz must be >= 0, got {rate_hz}")
        self.period_ns = round(1e9 / rate_hz) if rate_hz > 0.0 else 0
        self._next_ns: int | None = None
        self._kind: Hashable = None
        self._last_ns = 0
        self.skipped = 0

    def due(self, stamp_ns: int, kind: Hashable = None) -> bool:
        """Whether the sample stamped ``stamp_ns`` (ns) goes out. ``kind``: what a consumer must
        see at once when it changes (mode, hold); a change is always due. A stamp before the last
        published one (a clock reset) restarts the schedule."""
        if self.period_ns == 0:
            return True
        changed = kind != self._kind
        self._kind = kind
        nxt = self._next_ns
        if nxt is None or changed or stamp_ns < self._last_ns:  # start, new kind, clock reset
            self._next_ns = stamp_ns + self.period_ns
        elif stamp_ns >= nxt:  # on schedule, or restarted after a gap of a period or more
            self._next_ns = nxt + self.period_ns if stamp_ns < nxt + self.period_ns \
                else stamp_ns + self.period_ns
        else:
            self.skipped += 1
            return False
        self._last_ns = stamp_ns
        return True
