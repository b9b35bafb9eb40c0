"""The subscription table of an observer: a service that only watches the bus (the viewer, the
ROS 2 bridge) and republishes or draws what it sees, off the control path.

Each topic gets the message type the registry names (:func:`schemas.registry.type_for_topic`,
``health/*`` included); the kHz topics a big ring with the observer's own dispatch, the others
a small one, so that a slow observer never blocks a publisher and keeps only the newest
samples. :class:`StampDecimator` keeps at most one sample per period of *stamp* time per topic
(so a replay at any speed decimates the same), from ``schemas.codec.stamp_ns``.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any, Literal

from google.protobuf.message import Message

from schemas import codec
from schemas.registry import type_for_topic
from tdacm.errors import ConfigError


class StampDecimator:
    """At most one sample per ``periods_ns[topic]`` ns of stamp time (a topic not named: every
    sample). A stamp that goes back (a replay restarting, a clock reset) starts over."""

    def __init__(self, periods_ns: Mapping[str, int]) -> None:
        self.periods_ns = {k: int(v) for k, v in periods_ns.items() if v > 0}
        self._last: dict[str, int] = {}

    def skip(self, topic: str, msg: Message) -> bool:
        """True if ``msg`` comes inside its topic's period after the last one kept."""
        period = self.periods_ns.get(topic)
        if period is None:
            return False
        t = codec.stamp_ns(msg)
        last = self._last.get(topic)
        if last is not None and 0 <= t - last < period:
            return True
        self._last[topic] = t
        return False


def subscribe_observer(service: Any, topics: Iterable[str],
                       handler_for: Callable[[str], Callable[[Any], None]], *,
                       fast: Collection[str], fast_queue: int, slow_queue: int,
                       fast_dispatch: Literal["wake", "tick"] = "wake") -> None:
    """Subscribe ``service`` (a :class:`services.runtime.Service`, in its ``setup``) to each of
    ``topics`` with ``handler_for(topic)``: the ``fast`` ones with a ring of ``fast_queue``
    samples and ``fast_dispatch``, the others with ``slow_queue`` and ``wake``. A topic outside
    the registry is a ``ConfigError``."""
    for topic in topics:
        msg_type = type_for_topic(topic)
        if msg_type is None:
            raise ConfigError(f"{topic!r} is not a topic of schemas.registry")
        is_fast = topic in fast
        service.subscribe(topic, msg_type, handler_for(topic),
                          queue=fast_queue if is_fast else slow_queue,
                          dispatch=fast_dispatch if is_fast else "wake")


__all__ = ["StampDecimator", "subscribe_observer"]
