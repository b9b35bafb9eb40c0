"""Re-simulation: feed a service's logged inputs to its pure core and diff against its outputs.

``tdacm resim FILE --service controller`` (or ``--target pkg.module:factory`` for any core,
e.g. a changed controller to A/B against field data). A *target* is the pure core of a
service behind a small adapter (`ResimTarget`): the topics it reads, the topics it writes, and
``feed(topic, msg) -> [(topic, msg), ...]`` (what the service would publish on that input).
No clock, no bus, no threads: the core computes from message stamps only, and the inputs are
fed one by one in lock-step, so the same file gives bit-identical outputs on every run (the
report carries a SHA-256 of them, over every compared field: fields ignored as timing are left
out). Input order (``auto``: ``service`` if the target has an
``order`` method, else ``log``):

- ``service``: the target reconstructs the order its live service processed them in (the
  controller from the trigger and input seq of each logged status).

- ``log`` (default): the order the recorder received them (log time, ties by transport
  sequence), which is the order the live service saw them on the same router. This reproduces
  a live log, where transport jitter can deliver a later-stamped input first.
- ``stamp``: by header stamp (MCAP publish_time, ties by sequence then channel), the order of
  an ideal lock-step run; on a live log it shows what the jitter changed.

Outputs are matched to the logged ones per topic by stamp (the k-th with a stamp to the k-th
logged with it, so that a message lost on the way to the recorder shifts nothing; such losses
show as transport gaps of the log and excuse as many unmatched outputs), and compared field by
field
(`services.recorder.logtools.flatten` names): numbers within ``abs + rel * |logged|``, the rest
exactly. Tolerances are fnmatch patterns on ``topic.field`` (first match wins; default
`DEFAULT_TOLERANCE`); ``header.seq``, ``compute_ns`` and ``compute_cpu_ns`` are ignored by
default (transport and timing, not computation).
"""

from __future__ import annotations

import fnmatch
import hashlib
import importlib
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from google.protobuf.message import Message

from schemas.registry import type_by_name
from services.recorder.logtools import flatten
from services.runtime.logfile import LogFile, LogMessage
from tdacm.errors import ConfigError, DecodeError

DEFAULT_IGNORE = ("*.header.seq", "*.compute_ns", "*.compute_cpu_ns")
TARGETS: dict[str, str] = {
    "controller": "services.recorder.resim_targets:controller",
}
"""Service name -> ``module:factory`` of its resim target."""


@dataclass(frozen=True)
class Tolerance:
    """|resim - logged| <= abs + rel * |logged| for numbers; exact for the rest."""

    abs: float = 1e-9
    rel: float = 0.0


DEFAULT_TOLERANCE = Tolerance()


class ResimTarget(Protocol):
    """The pure core of a service, as resim drives it."""

    name: str
    input_topics: tuple[str, ...]
    output_topics: tuple[str, ...]

    def reset(self, metadata: dict[str, dict[str, str]]) -> None:
        """Start from the initial state (the log's metadata may carry the service config)."""

    def feed(self, topic: str, msg: Message) -> list[tuple[str, Message]]:
        """One input; the messages the service would publish in response."""
        ...


@dataclass
class FieldDiff:
    field: str
    compared: int = 0
    out_of_tolerance: int = 0
    max_abs: float = 0.0
    first_index: int = -1
    first_resim: Any = None
    first_logged: Any = None


@dataclass
class TopicReport:
    """`unmatched_resim`: produced, no logged message with that stamp; `log_gaps`: transport
    sequence numbers missing from the log on this topic (lost before the recorder), which
    excuse as many unmatched outputs."""

    topic: str
    logged: int = 0
    resim: int = 0
    matched: int = 0
    unmatched_logged: int = 0
    unmatched_resim: int = 0
    log_gaps: int = 0
    fields: dict[str, FieldDiff] = field(default_factory=dict)

    @property
    def failures(self) -> int:
        return sum(f.out_of_tolerance for f in self.fields.values())

    @property
    def ok(self) -> bool:
        return (self.failures == 0 and self.unmatched_logged == 0
                and self.unmatched_resim <= self.log_gaps)


@dataclass
class ResimReport:
    file: str
    target: str
    inputs_fed: int
    order: str
    digest: str
    topics: dict[str, TopicReport]
    settings: str = ""  # where the target's settings came from (the log's record, defaults)

    @property
    def ok(self) -> bool:
        return all(t.ok for t in self.topics.values())

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ok"] = self.ok
        for name, t in self.topics.items():
            d["topics"][name]["failures"] = t.failures
            d["topics"][name]["ok"] = t.ok
        return json.loads(json.dumps(d, default=repr))

    def format(self) -> str:
        lines = [f"resim {self.target} on {self.file}: {self.inputs_fed} inputs fed "
                 f"({self.order} order), outputs sha256 {self.digest[:16]}",
                 "RESULT: " + ("all outputs within tolerance" if self.ok else "DIFFERENCES")]
        if self.settings:
            lines.insert(1, f"settings: {self.settings}")
        for t in self.topics.values():
            lines.append(f"  {t.topic}: logged {t.logged}, resim {t.resim}, compared "
                         f"{t.matched}, fields out of tolerance: {t.failures}"
                         + (f", unmatched logged {t.unmatched_logged} / resim "
                            f"{t.unmatched_resim} (log gaps {t.log_gaps})"
                            if t.unmatched_logged or t.unmatched_resim else ""))
            worst = sorted(t.fields.values(), key=lambda f: -f.max_abs)
            for f in worst:
                if f.out_of_tolerance or f.max_abs > 0:
                    mark = "!!" if f.out_of_tolerance else "ok"
                    lines.append(
                        f"    {mark} {f.field}: max |diff| {f.max_abs:.3e} over {f.compared}"
                        + (f", {f.out_of_tolerance} out (first #{f.first_index}: resim "
                           f"{f.first_resim!r} vs logged {f.first_logged!r})"
                           if f.out_of_tolerance else ""))
        return "\n".join(lines)


def load_target(spec: str, overrides: list[str] | None = None,
                config: str | None = None, recorded: bool = True) -> ResimTarget:
    """A service name from `TARGETS` or ``module:factory``. With settings `overrides`
    (``key=value``) or a `config` file, the factory is called as ``factory(overrides, config)``
    (service targets take the service's settings), else with no argument; ``recorded=False``
    adds ``recorded=False`` (a service target then ignores the log's settings record, which
    it otherwise starts from: `services.recorder.resim_targets.ServiceTarget.reset`)."""
    path = TARGETS.get(spec, spec)
    mod_name, sep, attr = path.partition(":")
    if not sep:
        raise ConfigError(f"unknown resim service {spec!r}: expected one of {sorted(TARGETS)} "
                          f"or module:factory")
    try:
        factory = getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as e:
        raise ConfigError(f"cannot load resim target {path}: {e}") from e
    extra: dict[str, Any] = {} if recorded else {"recorded": False}
    target: ResimTarget = (factory(overrides, config, **extra) if (overrides or config or extra)
                           else factory())
    return target


def _decode(m: LogMessage) -> Message:
    cls = type_by_name(m.type_name)
    if cls is None:
        raise DecodeError(f"{m.topic}: type {m.type_name} has no generated module here")
    return cls.FromString(m.data)


def _inputs(lf: LogFile, target: ResimTarget, order: str) -> Iterator[LogMessage]:
    want = set(target.input_topics)
    if order == "service":
        yield from target.order(lf, list(lf.ordered(topics=want)), _decode)  # type: ignore
        return
    if order == "log":
        yield from lf.ordered(topics=want)
        return
    msgs = [m for m in lf.messages(topics=want)]
    msgs.sort(key=lambda m: (m.publish_time, m.sequence, m.channel_id))
    yield from msgs


def _stamp(msg: Message) -> int:
    if "header" in msg.DESCRIPTOR.fields_by_name:
        return int(msg.header.stamp_ns)  # type: ignore[attr-defined]
    if "timestamp" in msg.DESCRIPTOR.fields_by_name:
        ts = msg.timestamp  # type: ignore[attr-defined]
        return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)
    return 0


def _gaps(seqs: list[int]) -> int:
    s = sorted(set(seqs))
    return (s[-1] - s[0] + 1 - len(s)) if s else 0


def _tolerance(name: str, tolerances: list[tuple[str, Tolerance]]) -> Tolerance:
    for pat, tol in tolerances:
        if fnmatch.fnmatchcase(name, pat):
            return tol
    return DEFAULT_TOLERANCE


def _compare(rep: TopicReport, index: int, resim: Message, logged: Message,
             tolerances: list[tuple[str, Tolerance]], ignore: tuple[str, ...]) -> None:
    a = dict(flatten(resim))
    b = dict(flatten(logged))
    for key in sorted(set(a) | set(b)):
        name = f"{rep.topic}.{key}"
        if any(fnmatch.fnmatchcase(name, p) for p in ignore):
            continue
        fd = rep.fields.get(key)
        if fd is None:
            fd = rep.fields[key] = FieldDiff(key)
        fd.compared += 1
        va, vb = a.get(key), b.get(key)
        bad = False
        if isinstance(va, float | int) and isinstance(vb, float | int) and not isinstance(
                va, bool) and not isinstance(vb, bool):
            fa, fb = float(va), float(vb)
            if math.isnan(fa) or math.isnan(fb):
                diff, bad = (0.0, False) if math.isnan(fa) and math.isnan(fb) else (math.inf,
                                                                                   True)
            else:
                diff = abs(fa - fb)
                tol = _tolerance(name, tolerances)
                bad = diff > tol.abs + tol.rel * abs(fb)
            fd.max_abs = max(fd.max_abs, diff)
        else:
            bad = va != vb
            if bad:
                fd.max_abs = math.inf
        if bad:
            fd.out_of_tolerance += 1
            if fd.first_index < 0:
                fd.first_index, fd.first_resim, fd.first_logged = index, va, vb


def resim(path: str | Path, target: ResimTarget,
          tolerances: dict[str, Tolerance] | None = None,
          ignore: tuple[str, ...] = DEFAULT_IGNORE,
          order: Literal["auto", "service", "stamp", "log"] = "auto") -> ResimReport:
    """Run `target` over the logged inputs of `path` and diff its outputs (module docstring)."""
    lf = LogFile(path)
    metadata = lf.read_metadata()
    target.reset(metadata)
    produced: dict[str, list[Message]] = {t: [] for t in target.output_topics}
    digest = hashlib.sha256()
    n = 0
    if order == "auto":
        order = "service" if hasattr(target, "order") else "log"
    for m in _inputs(lf, target, order):
        for topic, out in target.feed(m.topic, _decode(m)):
            if topic not in produced:
                raise ConfigError(f"target {target.name} published on {topic}, not one of its "
                                  f"output_topics {target.output_topics}")
            produced[topic].append(out)
            digest.update(topic.encode())
            for key, value in flatten(out):  # ignored fields (timing) stay out of the digest
                if not any(fnmatch.fnmatchcase(f"{topic}.{key}", p) for p in ignore):
                    digest.update(f"{key}={value!r};".encode())
        n += 1
    tol = list((tolerances or {}).items())
    topics: dict[str, TopicReport] = {}
    for topic in target.output_topics:
        logged_msgs = list(lf.ordered(topics=[topic]))
        logged = [_decode(m) for m in logged_msgs]
        rep = topics[topic] = TopicReport(topic, logged=len(logged), resim=len(produced[topic]))
        rep.log_gaps = _gaps([m.sequence for m in logged_msgs])
        # pair by stamp (k-th with that stamp to k-th): a message lost before the recorder
        # must not shift every later pair
        by_stamp: dict[int, list[int]] = {}
        for j, b in enumerate(logged):
            by_stamp.setdefault(_stamp(b), []).append(j)
        for i, a in enumerate(produced[topic]):
            cands = by_stamp.get(_stamp(a))
            if not cands:
                rep.unmatched_resim += 1
                continue
            _compare(rep, i, a, logged[cands.pop(0)], tol, ignore)
            rep.matched += 1
        rep.unmatched_logged = sum(len(v) for v in by_stamp.values())
    return ResimReport(str(path), target.name, n, order, digest.hexdigest(), topics,
                       str(getattr(target, "settings_source", "")))


def parse_tolerance(items: Iterable[str]) -> dict[str, Tolerance]:
    """``["controller/status.e_s*=1e-6", "arm/cmd.values*=1e-9:1e-6"]`` (abs[:rel])."""
    out: dict[str, Tolerance] = {}
    for item in items:
        pat, sep, val = item.rpartition("=")
        if not sep or not pat:
            raise ConfigError(f"tolerance: expected PATTERN=ABS[:REL], got {item!r}")
        a, _, r = val.partition(":")
        try:
            out[pat] = Tolerance(float(a), float(r) if r else 0.0)
        except ValueError as e:
            raise ConfigError(f"tolerance {item!r}: {e}") from e
    return out
