"""Replay an MCAP log onto the bus: ``tdacm replay FILE`` or ``tdacm run recorder.replay``.

Messages go out in log-time order (ties broken by transport sequence, then channel), spaced by
their original log-time differences divided by `rate` (or back to back with
`as_fast_as_possible`). Payloads are the recorded bytes, unchanged (header stamps and header
sequences are the original ones) unless `restamp` shifts the stamps into the replay's time
base. Each topic gets a fresh publisher (new publisher id, transport sequence from 1) that
blocks rather than drops under congestion.

- `start_s`/`end_s`: seconds from the first message of the log.
- `include`/`exclude`: fnmatch globs on relative topics. ``health/*`` is excluded by default:
  the replayed services' health is not theirs to announce again.
- `replace`: only these topics are replayed; the other services run live. The same as
  `include`, plus `LISTEN_S` of listening first: a live publisher on a replaced topic is
  logged and counted (``live_publisher_on_replaced_topic``).
- `clock`: publish ``clock`` (tdacm.v1.Clock) carrying the log time (plus, when looping, the
  length of the earlier passes, so that the clock never goes back) before the messages of each
  instant, at most every `clock_period_s` of log time; a recorded ``clock`` topic is then
  dropped. Services run with ``clock=sim`` follow it.
- `loop`: start again at `start_s` after `end_s`.
- guard: the command, operator and safety topics (`guarded_topics`: ``vehicle/cmd``,
  ``arm/cmd``, ``operator/cmd``, ``safety/state``, ``safety/estop``, and ``mocap/pose``, which
  drives the real vehicle's position estimate) are not replayed while live services of the same
  robot are on the bus (liveliness tokens ``tdacm/<robot>/@live/<service>``, other than
  `live_ok`: routers, recorders, viewers, other replays), unless `force`. The check runs at start
  (refused: exit status 2, the reason and the live services named, nothing published) and goes
  on during the replay: a service that comes up stops it (exit status 1) before the next
  guarded message. Replaying into a live stack on purpose (a controller under test) is
  ``--force``.
"""

from __future__ import annotations

import collections
import fnmatch
import threading
import time
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from pydantic import Field, model_validator

from schemas import sim_pb2
from services.runtime import Publisher, RawSample, Service, ServiceSettings, run_service
from services.runtime.logfile import LogFile, LogMessage
from tdacm.errors import ConfigError

SLEEP_SLICE_S = 0.05  # longest single sleep, so that a stop request is seen quickly
LISTEN_S = 0.5  # with replace: listen this long for live publishers before replaying
LIVE_QUERY_S = 1.0  # how long the start-up liveliness query waits for replies
LIVE_SETTLE_S = 0.5  # and how long the tokens' history is then waited for
GUARDED_TOPICS = ("vehicle/cmd", "arm/cmd", "operator/cmd", "safety/state", "safety/estop",
                  "mocap/pose")


class ReplaySettings(ServiceSettings):
    """How to replay. Times in seconds of log time from the first message."""

    file: Path = Field(..., description="the MCAP file to replay")
    rate: float = Field(1.0, gt=0.0, le=1e6, description="speed-up of log time")
    as_fast_as_possible: bool = False
    loop: bool = False
    start_s: float = Field(0.0, ge=0.0)
    end_s: float | None = Field(None, gt=0.0)
    include: list[str] = Field(default_factory=list, description="topic globs (empty = all)")
    exclude: list[str] = Field(default_factory=lambda: ["health/*"])
    replace: list[str] = Field(default_factory=list,
                               description="replay only these topics; the rest stays live")
    clock: bool = Field(False, description="publish the log time on `clock`")
    clock_period_s: float = Field(0.001, gt=0.0)
    restamp: bool = Field(False, description="shift header stamps into the replay time base")
    max_loops: int = Field(0, ge=0, description="with loop: stop after this many (0 = forever)")
    force: bool = Field(False, description="replay the guarded topics even while live "
                        "services of this robot are on the bus")
    guarded_topics: list[str] = Field(default_factory=lambda: list(GUARDED_TOPICS),
                                      description="topics not replayed onto a live bus")
    live_ok: list[str] = Field(default_factory=lambda: ["router*", "recorder*", "viewer*",
                                                        "replay*"],
                               description="service globs whose presence is no live stack")

    @model_validator(mode="after")
    def _check(self) -> ReplaySettings:
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        if self.replace and self.include:
            raise ValueError("give replace or include, not both")
        return self


def _repeated(f: Any) -> bool:
    return bool(f.is_repeated) if hasattr(f, "is_repeated") else f.label == f.LABEL_REPEATED


def shift_stamp(msg: Any, offset_ns: int) -> None:
    """Add `offset_ns` to the stamp(s) of `msg` in place: ``header.stamp_ns``, a
    ``timestamp`` (google.protobuf.Timestamp), or those of a message field's items
    (``foxglove.FrameTransforms.transforms[i].timestamp``)."""
    fields = msg.DESCRIPTOR.fields_by_name
    if "header" in fields:
        msg.header.stamp_ns += offset_ns
        return
    ts_field = fields.get("timestamp")
    if ts_field is not None and ts_field.message_type is not None:
        ts = msg.timestamp
        total = ts.seconds * 1_000_000_000 + ts.nanos + offset_ns
        ts.seconds, ts.nanos = divmod(total, 1_000_000_000)
        return
    for f in msg.DESCRIPTOR.fields:
        if f.message_type is None or f.message_type.GetOptions().map_entry:
            continue
        if "timestamp" not in f.message_type.fields_by_name:
            continue
        value = getattr(msg, f.name)
        for item in (value if _repeated(f) else [value]):
            shift_stamp(item, offset_ns)


class ReplayService(Service[ReplaySettings]):
    name = "replay"
    settings_type = ReplaySettings

    def setup(self) -> None:
        s = self.settings
        self.lf = LogFile(s.file)
        self._include = list(s.replace or s.include)
        self._exclude = list(s.exclude) + (["clock"] if s.clock else [])
        self._replay_pubs: dict[int, Publisher[Any]] = {}
        self._classes: dict[int, Any] = {}
        self._clock_pub = (self.publisher("clock", sim_pb2.Clock, reliable_block=True)
                           if s.clock else None)
        self.published = 0
        self.loops_done = 0
        self.done = threading.Event()
        self._listening = bool(s.replace)
        self._live_seen: set[str] = set()
        for t in s.replace:
            self.subscribe_raw(self.key(t), self._on_live, queue=16)
        self._guarded = self._guarded_topics()
        self._live_services: set[str] = set()
        self._live_events: collections.deque[tuple[str, bool]] = collections.deque()
        self._live_sub: Any = None
        if self._guarded and not s.force:
            self._guard_live_bus()
        self.spawn(self._replay, "replay")

    # -- the live-bus guard ----------------------------------------------------------------------
    def _guarded_topics(self) -> set[str]:
        """Guarded topics this replay would publish: from the file's summary, or (a file cut
        short has none) every guarded topic the filters let through."""
        topics: set[str] | None = None
        try:
            with open(self.settings.file, "rb") as f:
                summary = make_reader(f).get_summary()
            if summary is not None:
                topics = {c.topic for c in summary.channels.values()}
        except (McapError, OSError, ValueError, EOFError):
            topics = None
        cand = set(self.settings.guarded_topics)
        return {t for t in (cand if topics is None else cand & topics) if self._wanted(t)}

    def _is_live_service(self, name: str) -> bool:
        return name != self.instance and not any(
            fnmatch.fnmatchcase(name, g) for g in self.settings.live_ok)

    def _guard_live_bus(self) -> None:
        """Refuse (ConfigError, exit status 2) while live services of this robot are present;
        then keep watching their tokens (a service that comes up stops the replay)."""
        assert self.session is not None
        prefix = self.key("@live") + "/"

        def on_token(sample: Any) -> None:  # Zenoh thread: enqueue only
            name = str(sample.key_expr).removeprefix(prefix)
            self._live_events.append((name, str(sample.kind).endswith("PUT")))

        self._live_sub = self.session.liveliness().declare_subscriber(
            self.key("@live/**"), on_token, history=True)
        # a liveliness query right after the session opens can miss tokens (seen: 1 of 3 missed
        # every one), so the subscriber's history is waited for as well, and both are joined
        replies = self.session.liveliness().get(self.key("@live/**"), timeout=LIVE_QUERY_S)
        got = {str(r.ok.key_expr).removeprefix(prefix) for r in replies if r.ok}
        time.sleep(LIVE_SETTLE_S)
        live = {n for n in self._live_now() | got if self._is_live_service(n)}
        if live:
            self.health.count("refused_live_bus")
            raise ConfigError(
                f"refusing to replay {', '.join(sorted(self._guarded))} onto a bus where live "
                f"services of robot {self.settings.robot} are present: {', '.join(sorted(live))} "
                f"(liveliness tokens {prefix}*). Stop them, replay other topics "
                f"(--exclude), or pass --force")

    def _live_now(self) -> set[str]:
        """Live services (other than `live_ok`) per the liveliness events so far."""
        while self._live_events:
            name, alive = self._live_events.popleft()
            if alive:
                self._live_services.add(name)
            else:
                self._live_services.discard(name)
        return {n for n in self._live_services if self._is_live_service(n)}

    def _on_live(self, raw: RawSample) -> None:
        """A sample on a replaced topic before we publish: a live publisher; say so once."""
        if not self._listening:
            return
        if raw.key not in self._live_seen:
            self._live_seen.add(raw.key)
            self.log.warning("%s also has a live publisher: stop it when replacing it", raw.key)
            self.health.count("live_publisher_on_replaced_topic")

    def _wanted(self, topic: str) -> bool:
        if self._include and not any(fnmatch.fnmatchcase(topic, g) for g in self._include):
            return False
        return not any(fnmatch.fnmatchcase(topic, g) for g in self._exclude)

    def _publisher(self, m: LogMessage) -> Publisher[Any]:
        pub = self._replay_pubs.get(m.channel_id)
        if pub is None:
            if m.topic.startswith("tdacm/"):
                raise ConfigError(f"{m.topic}: files recorded with all_robots cannot be "
                                  f"replayed; record one robot")
            cls = self.lf.message_class(m.topic)
            if cls is None:
                raise ConfigError(f"{self.lf.path}: topic {m.topic} has no protobuf schema")
            self._classes[m.channel_id] = cls
            pub = self.publisher(m.topic, cls, reliable_block=True)
            self._replay_pubs[m.channel_id] = pub
        return pub

    def _sleep_until(self, due_mono_ns: int) -> bool:
        """Sleep until `due_mono_ns` (time.monotonic_ns); False if stopping."""
        while True:
            if self.stopping.is_set():
                return False
            left = (due_mono_ns - time.monotonic_ns()) * 1e-9
            if left <= 0:
                return True
            time.sleep(min(left, SLEEP_SLICE_S))

    def _publish_clock(self, t_ns: int) -> None:
        assert self._clock_pub is not None
        c = sim_pb2.Clock(rate=0.0 if self.settings.as_fast_as_possible else self.settings.rate)
        c.header.stamp_ns = t_ns
        c.header.frame_id = "replay"
        self._clock_pub.put(c)

    def _replay(self) -> None:
        s = self.settings
        if s.replace:  # listen for live publishers on the replaced topics first
            self._sleep_until(time.monotonic_ns() + int(LISTEN_S * 1e9))
            self._listening = False
        loop_offset = 0
        first_log: int | None = None
        while not self.stopping.is_set():
            t_begin: int | None = None
            wall0 = time.monotonic_ns()
            next_clock = None
            last_log = None
            restamp_offset = 0
            for m in self.lf.ordered():
                if first_log is None:
                    first_log = m.log_time
                if t_begin is None:
                    t_begin = first_log + int(s.start_s * 1e9)
                    restamp_offset = (loop_offset if s.clock else time.time_ns() - t_begin)
                if m.log_time < t_begin:
                    continue
                if s.end_s is not None and m.log_time > first_log + int(s.end_s * 1e9):
                    break
                if not self._wanted(m.topic):
                    continue
                if not s.as_fast_as_possible and not self._sleep_until(
                        wall0 + int((m.log_time - t_begin) / s.rate)):
                    return
                if self.stopping.is_set():
                    return
                clock_t = m.log_time + loop_offset
                if self._clock_pub is not None and (next_clock is None or clock_t >= next_clock):
                    self._publish_clock(clock_t)
                    next_clock = clock_t + int(s.clock_period_s * 1e9)
                if self._live_sub is not None and m.topic in self._guarded and (
                        live := self._live_now()):
                    self.log.error("live services came up (%s): stopping before replaying "
                                   "%s (--force replays onto a live bus)",
                                   ", ".join(sorted(live)), m.topic)
                    self.health.count("stopped_live_bus")
                    self._failed = True
                    self.stop()
                    return
                pub = self._publisher(m)
                payload = m.data
                if s.restamp:
                    msg = self._classes[m.channel_id].FromString(payload)
                    shift_stamp(msg, restamp_offset)
                    payload = msg.SerializeToString()
                pub.put_bytes(payload)
                self.published += 1
                last_log = m.log_time
            self.loops_done += 1
            self.health.count("loops")
            if not s.loop or (s.max_loops and self.loops_done >= s.max_loops) or (
                    last_log is None):
                break
            assert t_begin is not None
            loop_offset += last_log - t_begin + int(s.clock_period_s * 1e9)
        self.health.count("published", self.published)
        self.log.info("replayed %d messages of %s (%d pass%s)", self.published, self.lf.path,
                      self.loops_done, "" if self.loops_done == 1 else "es")
        self.done.set()
        time.sleep(0.2)  # let the last samples leave before the session closes
        self.stop()

    def teardown(self) -> None:
        if self._live_sub is not None:
            self._live_sub.undeclare()


def main(argv: list[str] | None = None) -> int:
    return run_service(ReplayService, argv)
