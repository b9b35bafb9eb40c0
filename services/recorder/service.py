"""The recorder service: ``tdacm/<robot>/**`` (or chosen topics) -> MCAP, off the receive path.

``tdacm run recorder --set out=runs/flight.mcap --set 'topics=["force/wrench", "camera/*"]'``
or ``tdacm record``. Samples are taken undecoded from a Zenoh FIFO channel by a pull thread,
queued and written by `services.recorder.writer.Recorder` on its own thread.
Health counters: ``written``, ``chunked`` (messages in closed chunks: a crash of this process
keeps them), ``synced`` (and fsynced, with ``fsync``: a power loss keeps them), ``fsyncs``,
``dropped``, ``late``, ``transport_gaps``, ``unrecovered`` (samples
of a caching publisher that its cache no longer held when the recorder asked), ``unknown_type``,
``no_stamp``, ``bad_payload``, ``queue_depth_max``, ``bytes``; fault ``write_error`` when the
disk is full or the path unwritable (the service then stops with exit status 1, the file kept
readable). The same counters end up in the file's ``tdacm.recording_stats`` metadata.

Self-describing: ``tdacm.recording`` names the package version and git revision, and each
service on the bus (those up before the recorder and those started later) gets a metadata
record ``tdacm.settings.<instance>`` with its effective settings, version and revision
(services/recorder/settings_log.py; counters ``settings_records``, ``settings_missing``), which
``tdacm resim`` and ``tdacm experiment score`` read instead of a ``--config``.
"""

from __future__ import annotations

import datetime as dt
import fnmatch
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext
from pydantic import Field

from services.recorder.schema_registry import type_name_from_encoding
from services.recorder.settings_log import SettingsCollector
from services.recorder.writer import (
    META_CONFIG,
    META_RECORDING,
    McapFileSink,
    Recorder,
    RecorderError,
    RotationPolicy,
)
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.bus import ATTACHMENT, zenoh_config
from services.runtime.provenance import git_revision, package_version

GIL_SWITCH_S = 0.0005
COUNTERS = ("written", "dropped", "late", "transport_gaps", "unrecovered", "unknown_type",
            "no_stamp", "bad_payload", "chunked", "synced", "fsyncs")


class RecorderSettings(ServiceSettings):
    """What to record and how. Paths are relative to the working directory."""

    out: Path = Field(Path("runs/{robot}_{utc}.mcap"),
                      description="output file; {robot} and {utc} (YYYYmmddTHHMMSSZ) expand")
    topics: list[str] = Field(default_factory=lambda: ["**"],
                              description="relative topics under tdacm/<robot>/, Zenoh wildcards")
    exclude: list[str] = Field(default_factory=list,
                               description="relative topic globs (fnmatch) not to record")
    all_robots: bool = Field(False, description="record tdacm/** (topic names keep the robot)")
    chunk_kib: int = Field(256, ge=4, le=65536, description="uncompressed chunk size")
    flush_period_s: float = Field(1.0, gt=0.0, le=60.0,
                                  description="close a chunk at least this often (crash loss)")
    rotate_mb: float | None = Field(None, gt=0.0, description="new file after this many MB")
    rotate_s: float | None = Field(None, gt=0.0, description="new file after this much log time")
    max_queue: int = Field(200_000, ge=16, description="samples waiting for the writer")
    max_queue_mb: float = Field(256.0, gt=0.0, description="payload bytes waiting for the writer")
    receive_queue: int = Field(100_000, ge=16,
                               description="Zenoh FIFO per filter (samples); full = back-pressure")
    so_rcvbuf_kib: int = Field(4096, ge=64, le=1 << 20,
                               description="TCP receive buffer of the recording session (the "
                                           "kernel caps it at net.core.rmem_max)")
    recover: bool = Field(True, description="fetch samples lost in transport again from the "
                          "publishers' recovery caches (zenoh.recovery_cache)")
    duration_s: float = Field(0.0, ge=0.0, description="stop after this long (0 = until stopped)")
    deploy_config: Path | None = Field(None, description="deployment file to embed as metadata")
    fsync: bool = Field(False, description="fsync every closed chunk (by size or by "
                        "flush_period_s) and the new file's directory: a power loss then loses "
                        "at most the chunk in progress (on in deploy/aircraft.yaml). Off here: "
                        "in the sim a process crash is the failure that matters, and closed "
                        "chunks are in the kernel already; an fsync per chunk costs a disk "
                        "flush, 1-30 ms on the writer thread")


def expand_out(template: Path, robot: str, now: dt.datetime | None = None) -> Path:
    now = now or dt.datetime.now(dt.UTC)
    return Path(str(template).format(robot=robot, utc=now.strftime("%Y%m%dT%H%M%SZ")))


class RecorderService(Service[RecorderSettings]):
    name = "recorder"
    settings_type = RecorderSettings

    def setup(self) -> None:
        s = self.settings
        # Python threads here (pull, writer, loop) share the GIL; a short switch interval keeps
        # any of them, and the Zenoh threads that call into Python, from waiting 5 ms for it.
        sys.setswitchinterval(GIL_SWITCH_S)
        out = expand_out(s.out, s.robot)
        meta: dict[str, dict[str, str]] = {
            META_RECORDING: {
                "robot": s.robot, "git_revision": git_revision(), "host": platform.node(),
                "tdacm_version": package_version(),
                "started_utc": dt.datetime.now(dt.UTC).isoformat(),
                "topics": json.dumps(s.topics), "exclude": json.dumps(s.exclude),
                "recorder_settings": s.model_dump_json(),
            }}
        if s.deploy_config is not None:
            try:
                text = s.deploy_config.read_text()
            except OSError as e:
                raise RecorderError(e.errno, f"cannot read deploy_config {s.deploy_config}: "
                                             f"{e.strerror}") from e
            meta[META_CONFIG] = {"path": str(s.deploy_config), "text": text}
        rotation = RotationPolicy(
            max_bytes=int(s.rotate_mb * 1e6) if s.rotate_mb is not None else None,
            max_duration_s=s.rotate_s)
        sink = McapFileSink(out, metadata=meta, chunk_size=s.chunk_kib * 1024,
                            rotation=rotation, fsync=s.fsync)
        self.rec = Recorder(sink, max_queue=s.max_queue,
                            max_queue_bytes=int(s.max_queue_mb * 1e6),
                            flush_period_s=s.flush_period_s, on_error=self._on_write_error)
        self.stats = self.rec.stats
        self._reported: dict[str, int] = {}
        self._prefix = "tdacm/" if s.all_robots else f"tdacm/{s.robot}/"
        self._topic_cache: dict[str, str | None] = {}
        filters = ["**"] if s.all_robots else s.topics
        # Own Zenoh subscribers with a Rust-side FIFO (not the runtime's Python-callback
        # inbox): the Zenoh receive thread never waits for the GIL, so a busy writer cannot
        # back-pressure the router into dropping samples. A pull thread per filter drains it.
        # They live on a session of their own whose TCP receive buffer is large: if the recorder
        # process is descheduled for a while, the kernel holds the data instead of the router's
        # send queue filling up and dropping (the publishers' DROP congestion control).
        cfg = zenoh_config(self.settings.zenoh)
        cfg.insert_json5("transport/link/tcp/so_rcvbuf", str(s.so_rcvbuf_kib * 1024))
        self._rx_session = zenoh.open(cfg)
        # Advanced subscribers with recovery: a gap in a caching publisher's sequence (the
        # router dropped for this lagging session) is filled from that publisher's cache, and
        # the samples after it are held back until then, so the file stays whole and in order.
        # What could not be recovered is reported by the miss listeners (``unrecovered``).
        self._zsubs: list[Any] = []
        self._miss: list[Any] = []
        for f in filters:
            k = self._prefix + f.strip("/")
            fifo: Any = zenoh.handlers.FifoChannel(s.receive_queue)
            sub: Any
            if s.recover:
                sub = zenoh.ext.declare_advanced_subscriber(
                    self._rx_session, k, fifo,
                    recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True))
                self._miss.append(sub.sample_miss_listener(zenoh.handlers.FifoChannel(4096)))
            else:
                sub = self._rx_session.declare_subscriber(k, fifo)
            self._zsubs.append(sub)
        self._pullers = [self.spawn(lambda sub=sub: self._pull(sub), name=f"pull-{i}")
                         for i, sub in enumerate(self._zsubs)]
        self.every(s.health_period_s, self._report)
        # every service's settings record, asked for on its liveliness token (settings_log.py)
        assert self.session is not None
        self._settings = SettingsCollector(self.session, "*" if s.all_robots else s.robot,
                                           self.rec.add_metadata, self.health.count)
        self.every(0.2, lambda _now: self._settings.poll(), "settings")
        if s.duration_s > 0:
            self._t_end = self.clock.now_ns() + int(s.duration_s * 1e9)
            self.every(0.05, self._check_duration)
        self.log.info("recording %s -> %s", ", ".join(self._prefix + f for f in filters),
                      sink.current_path)

    def _topic(self, key_expr: str) -> str | None:
        t = self._topic_cache.get(key_expr, "")
        if t != "":
            return t
        topic: str | None = key_expr[len(self._prefix):] if key_expr.startswith(
            self._prefix) else key_expr
        if topic is not None and any(fnmatch.fnmatchcase(topic, g)
                                     for g in self.settings.exclude):
            topic = None
        if len(self._topic_cache) < 10_000:
            self._topic_cache[key_expr] = topic
        return topic

    def _pull(self, sub: Any) -> None:
        """Pull thread: take samples off the Zenoh FIFO and queue them for the writer.

        log_time is the time the sample is taken off the FIFO (= its arrival, unless the
        recorder is CPU-starved, when the FIFO absorbs the burst instead of the transport
        dropping it).
        """
        idle = 0.002  # the FIFO holds what arrives meanwhile
        while True:
            sample = sub.try_recv()
            if sample is None:
                if self.stopping.is_set():
                    return  # drained
                time.sleep(idle)
                continue
            self.on_sample(sample, time.time_ns())

    def on_sample(self, sample: Any, rx_ns: int) -> None:
        """Find topic, type and transport sequence; append to the writer's queue."""
        key = str(sample.key_expr)
        topic = self._topic(key)
        if topic is None:
            return
        type_name = type_name_from_encoding(str(sample.encoding))
        if type_name is None:
            self.stats.unknown_type += 1
            return
        pid = seq = 0
        att = sample.attachment
        if att is not None:
            b = att.to_bytes()
            if len(b) == ATTACHMENT.size:
                pid, seq = ATTACHMENT.unpack(b)
        self.rec.offer(key, topic, type_name, sample.payload.to_bytes(), rx_ns, seq, pid)

    def _on_write_error(self, e: RecorderError) -> None:
        self.health.set_fault("write_error", True, str(e))
        self.log.error("recording stopped: %s", e)
        self._failed = True
        self.stop()

    def _check_duration(self, now_ns: int) -> None:
        if now_ns >= self._t_end:
            self.log.info("duration reached: stopping")
            self.stop()

    def trim_ready(self) -> bool:
        """Trim the heap once a burst has drained (the FIFOs and the write queue)."""
        return self.rec.queued < 1000

    def _report(self, now_ns: int = 0) -> None:
        st = self.stats
        for listener in self._miss:
            while (miss := listener.try_recv()) is not None:
                st.unrecovered += miss.nb
        values: dict[str, Any] = {k: getattr(st, k) for k in COUNTERS}
        values["bytes"] = st.bytes_payload
        values["queue_depth_max"] = self.rec.max_queue_seen
        values["files"] = st.files
        for k, v in values.items():
            delta = int(v) - self._reported.get(k, 0)
            if delta:
                self.health.count(k, delta)
                self._reported[k] = int(v)

    def teardown(self) -> None:
        if not hasattr(self, "rec"):  # setup failed before the sink opened: nothing to close
            return
        if hasattr(self, "_settings"):
            self._settings.poll()  # the replies in by now
            self._settings.close()
        for t in getattr(self, "_pullers", []):  # they drain their FIFO, then return
            t.join(10.0)
        self._report()  # misses seen up to here
        for listener in getattr(self, "_miss", []):
            listener.undeclare()
        self._miss = []
        for sub in getattr(self, "_zsubs", []):
            sub.undeclare()
        if hasattr(self, "_rx_session"):
            self._rx_session.close()
        self._report()
        try:
            self.rec.close()
        except RecorderError as e:
            self.log.error("%s", e)
            self._failed = True
            return
        self.log.info("recorded %d messages (%d dropped, %d transport gaps) to %s",
                      self.stats.written, self.stats.dropped,
                      self.stats.transport_gaps,
                      ", ".join(str(p) for p in self.rec.sink.files))


def main(argv: list[str] | None = None) -> int:
    return run_service(RecorderService, argv)
