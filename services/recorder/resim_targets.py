"""Resim targets of the project's services (see `services.recorder.resim.ResimTarget`).

`ServiceTarget` drives a service's *own* handlers, with no session: it builds the service from
its settings, runs its ``setup()`` with ``publisher``/``subscribe`` answered by capture sinks
(nothing is sent anywhere), and then calls the handler of each input topic with the decoded
message, exactly as the runtime would after its checks (wrong type and non-finite values are
rejected the same way). So resim runs the same decode -> pure core -> encode code as the live
service, and nothing is copied here. Services with timers or I/O threads are refused: their
outputs depend on the clock, not only on their inputs.

``controller`` = the controller service (``services.controller.service``, imported: the one
import of a service by another, named in pyproject.toml's import contracts; its handlers feed
``tdacm.control.core.ControllerCore``). Its ``controller/status`` carries the trigger and the
header seq of the input of each loop step, so `ControllerTarget.order` feeds the triggering
inputs in the order the live service processed them (its loop drains inputs in batches, which
the recorder cannot see); the other inputs (state, reference) go in by receive time.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from typing import Any

from google.protobuf.message import Message

# The one service-to-service import, named in the import contracts (pyproject.toml): resim
# checks the live service's own decode -> core -> encode code, so it must run that code, and
# an explicit import shows the dependency where an importlib string hid it.
from services.controller.service import ControllerService
from services.runtime import Service
from services.runtime.bus import nonfinite_field
from services.runtime.logfile import LogFile, LogMessage
from services.runtime.provenance import META_SETTINGS_PREFIX, REDACTED, settings_from_metadata
from services.runtime.settings import load_settings
from tdacm.errors import ConfigError


class _Sink:
    """Stands in for a Publisher: fills header.seq like the runtime and keeps the message."""

    def __init__(self, topic: str, out: list[tuple[str, Message]]) -> None:
        self.topic = topic
        self._out = out
        self._seq = 0

    def put(self, msg: Message) -> int:
        self._seq += 1
        copy = type(msg)()
        copy.CopyFrom(msg)
        if "header" in copy.DESCRIPTOR.fields_by_name:
            copy.header.seq = self._seq  # type: ignore[attr-defined]
        self._out.append((self.topic, copy))
        return self._seq

    def put_bytes(self, payload: bytes, seq_hint: int | None = None) -> int:
        raise ConfigError(f"resim: {self.topic} publishes raw bytes; not supported")


class _Input:
    """Stands in for a Subscription (what setup() may keep and read)."""

    def __init__(self, topic: str, msg_type: Any, handler: Callable[[Any], None] | None,
                 validate: Callable[[Any], str | None] | None, check_finite: bool) -> None:
        self.topic, self.msg_type, self.handler = topic, msg_type, handler
        self.validate, self.check_finite = validate, check_finite
        self.latest: Any = None

    def age_s(self) -> float:
        return 0.0

    def is_stale(self) -> bool:
        return False


class ServiceTarget:
    """Resim target built from a Service class (module docstring)."""

    def __init__(self, service_cls: type[Service[Any]], overrides: list[str] | None = None,
                 config: str | None = None, recorded: bool = True) -> None:
        self._cls = service_cls
        self.name = self._cls.name
        self._overrides = list(overrides or [])
        self._config = config
        self._recorded = recorded
        self.rejected = 0
        self.settings_source = "defaults"
        self._build()

    def _build(self, base: dict[str, Any] | None = None) -> None:
        settings = load_settings(self._cls.settings_type, self._config, self._overrides,
                                 environ={}, base=base)
        svc = self._cls(settings)
        self._out: list[tuple[str, Message]] = []
        self._inputs: dict[str, _Input] = {}
        self._pubs: dict[str, _Sink] = {}

        def publisher(topic: str, msg_type: Any, **_: Any) -> _Sink:
            sink = self._pubs[topic] = _Sink(topic, self._out)
            return sink

        def subscribe(topic: str, msg_type: Any, handler: Any = None, *,
                      validate: Any = None, check_finite: bool = True, **_: Any) -> _Input:
            inp = self._inputs[topic] = _Input(topic, msg_type, handler, validate, check_finite)
            return inp

        def refuse(*_: Any, **__: Any) -> None:
            raise ConfigError(f"resim: service {self.name} uses timers or threads; its outputs "
                              f"depend on the clock, not only on its inputs")

        svc.publisher = publisher
        svc.subscribe = subscribe
        svc.subscribe_raw = refuse
        svc.every = refuse
        svc.spawn = refuse
        svc.resim = True
        svc.setup()
        self._svc = svc
        self.input_topics = tuple(self._inputs)
        self.output_topics = tuple(self._pubs)

    def reset(self, metadata: dict[str, dict[str, str]]) -> None:
        """Rebuild the service: from the log's settings record of it when there is one (and
        ``recorded``), with ``config`` and ``overrides`` on top; else from the defaults."""
        found = recorded_settings(metadata, self._cls) if self._recorded else None
        if found is None:
            given = " + ".join(x for x in ("--config" if self._config else "",
                                           "--set" if self._overrides else "") if x)
            self.settings_source = ("defaults" + (f" + {given}" if given else "")
                                    + (": the log has no settings record of this service "
                                       "(recorded before 2026-12-22?)" if self._recorded else ""))
            self._build()
            return
        name, base = found
        on_top = " + --config" if self._config else ""
        on_top += " + --set" if self._overrides else ""
        self.settings_source = f"recorded ({name}){on_top}"
        self._build(base)

    def feed(self, topic: str, msg: Message) -> list[tuple[str, Message]]:
        inp = self._inputs[topic]
        if not isinstance(msg, inp.msg_type):
            raise ConfigError(f"{topic}: expected {inp.msg_type.DESCRIPTOR.full_name}, got "
                              f"{msg.DESCRIPTOR.full_name}")
        problem = nonfinite_field(msg) if inp.check_finite else None
        if problem is None and inp.validate is not None:
            problem = inp.validate(msg)
        if problem is not None:  # the runtime rejects it before the handler: so do we
            self.rejected += 1
            return []
        inp.latest = msg
        self._out.clear()
        if inp.handler is not None:
            inp.handler(msg)
        out = list(self._out)
        self._out.clear()
        return out


def recorded_settings(metadata: dict[str, dict[str, str]], cls: type[Service[Any]]
                      ) -> tuple[str, dict[str, Any]] | None:
    """(metadata name, settings) of ``cls``'s settings record in a log's metadata, or None.
    Of several instances of the service, the one named as the service; redacted secrets are
    left to their defaults. ConfigError when several instances leave it ambiguous."""
    mine = {n: m for n, m in metadata.items()
            if n.startswith(META_SETTINGS_PREFIX) and m.get("service") == cls.name}
    if not mine:
        return None
    name = META_SETTINGS_PREFIX + cls.name
    if name not in mine:
        if len(mine) > 1:
            raise ConfigError(f"the log records {len(mine)} instances of {cls.name} "
                              f"({', '.join(sorted(mine))}): pass --config/--set and "
                              f"--ignore-recorded-settings")
        name = next(iter(mine))
    try:
        values = settings_from_metadata(mine[name])
    except (KeyError, ValueError) as e:
        raise ConfigError(f"{name}: not a settings record ({e})") from e
    defaults = cls.settings_type().model_dump(mode="json")

    def unredact(tree: dict[str, Any], dflt: Any) -> dict[str, Any]:
        out = {}
        for k, v in tree.items():
            d = dflt.get(k) if isinstance(dflt, dict) else None
            if v == REDACTED:
                out[k] = d
            else:
                out[k] = unredact(v, d) if isinstance(v, dict) else v
        return out

    return name, unredact(values, defaults)


TRIGGER_TOPICS = {"lines": "vision/lines", "wrench": "force/wrench",
                  "safety": "safety/state", "operator": "operator/cmd"}
STATE_TRIGGERS = ("safety/state", "operator/cmd")
SENSOR_TRIGGERS = ("vision/lines", "force/wrench")
"""Triggers the service's receive ring keeps newest-only: a sample can be replaced unseen."""
HELD_STATE_FIELDS = {"vehicle/state": "vehicle_seq", "arm/state": "arm_seq",
                     "controller/reference": "reference_seq", "vision/lines": "lines_seq",
                     "force/wrench": "wrench_seq"}
"""The inputs the core holds and the status field naming the one each step held."""


class ControllerTarget(ServiceTarget):
    """The controller service, fed in the order its statuses say it ran."""

    def __init__(self, overrides: list[str] | None = None, config: str | None = None,
                 recorded: bool = True) -> None:
        super().__init__(ControllerService, overrides, config, recorded)

    def order(self, lf: LogFile, inputs: list[LogMessage],
              decode: Callable[[LogMessage], Message]) -> list[LogMessage]:
        """Triggering inputs in the order of the logged ``controller/status`` (trigger,
        input_seq); a status lost on the way to the recorder (a gap in its sequence) is given
        the earliest unnamed trigger received between its neighbours'. A triggering input no
        status names was either a no-op step (same stamp as the step before: dt = 0, it only
        updates the held input; fed right after that step) or dropped by the service's
        receive ring under load (not fed; counted in `skipped`); the statuses' ``lines_seq``
        and ``wrench_seq`` (the inputs each step held) tell the two apart, and without them
        (older logs) the stamp does. Held inputs (states, reference), and a safety state or
        an operator command that took no step (OK, START, RESET_SAFETY), go by receive time,
        placed as the service's loop passes drain them. On a log whose statuses name every
        input their step held (``vehicle_seq``, ...; since 2026-12-15) each held input goes in
        just before the first step that names it instead (:meth:`_exact`)."""
        by_key: dict[tuple[str, int], int] = {}
        for i, m in enumerate(inputs):
            if m.topic in TRIGGER_TOPICS.values():
                by_key[(m.topic, decode(m).header.seq)] = i  # type: ignore[attr-defined]
        steps, states, named, held = _status_steps(lf, decode, by_key)
        _fill_lost_steps(steps, inputs, by_key, named)
        steps_known = [i for i in steps if i is not None]
        states_known = [h for i, h in zip(steps, states, strict=True) if i is not None]
        unnamed = [i for i in by_key.values() if i not in named]
        key_of = {i: k for k, i in by_key.items()}
        self.skipped = 0
        # the supervisor's and the operator's word take a step for some values only (a level
        # above OK, STOP), and otherwise just set the core's state (OK after a reset, START):
        # those go by receive time, as the held inputs do, and are never dropped by a ring
        by_time = {i for i in unnamed if key_of[i][0] in STATE_TRIGGERS}
        if any(h is not None and any(h.values()) for h in states_known):
            return self._exact(inputs, decode, steps_known, states_known, by_time)
        last_step_at = {inputs[i].publish_time: k for k, i in enumerate(steps_known)}
        # statuses since 2026-12-15 name the lines and wrench each step held: a no-op trigger
        # was held by a later step, one the receive ring replaced was not (the stamp alone
        # cannot tell them apart when it equals a step's, as a lines and a wrench sensed in
        # the same millisecond do)
        provenance = any(seq > 0 for _, seq in held)
        after_step: dict[int, list[int]] = {}
        for i in sorted(set(unnamed) - by_time):
            k = last_step_at.get(inputs[i].publish_time)
            replaced = (provenance and key_of[i][0] in SENSOR_TRIGGERS
                        and key_of[i] not in held)
            if k is None or replaced:
                self.skipped += 1
            else:
                after_step.setdefault(k, []).append(i)
        return _interleave(inputs, steps_known, after_step, set(by_key.values()) - by_time)

    def _exact(self, inputs: list[LogMessage], decode: Callable[[LogMessage], Message],
               steps: list[int], states: list[dict[str, int] | None],
               by_time: set[int]) -> list[LogMessage]:
        """The order when every status names the inputs its step held (logs since
        2026-12-15): before each step, each held input up to the one its status names, so a
        state or a lines message that came in the middle of a starved loop pass, or as a
        no-op (stamped at or before the step before), lands where the live core took it. A
        lines or wrench message no step ran on and none held was replaced in the receive
        ring: it is not fed (``skipped``)."""
        stepped = set(steps)
        positions: dict[tuple[str, int], list[int]] = {}  # (topic, seq) -> positions in topic
        per_topic: dict[str, list[int]] = {t: [] for t in HELD_STATE_FIELDS}
        for j, m in enumerate(inputs):
            if m.topic in per_topic and j not in stepped:
                seq = int(decode(m).header.seq)  # type: ignore[attr-defined]
                positions.setdefault((m.topic, seq), []).append(len(per_topic[m.topic]))
                per_topic[m.topic].append(j)
        cursor = dict.fromkeys(per_topic, 0)
        pending = sorted(by_time)  # OK / START: by receive time
        out: list[LogMessage] = []
        self.skipped = 0

        def feed(topic: str, upto: int) -> None:  # per_topic[topic][cursor:upto]
            for j in per_topic[topic][cursor[topic]:upto]:
                if topic in SENSOR_TRIGGERS and j != per_topic[topic][upto - 1]:
                    self.skipped += 1  # replaced in the ring by a newer one before a step
                    continue
                out.append(inputs[j])
            cursor[topic] = max(cursor[topic], upto)

        for k, i in enumerate(steps):
            while pending and inputs[pending[0]].log_time <= inputs[i].log_time:
                out.append(inputs[pending.pop(0)])
            h = states[k]
            for topic, lst in per_topic.items():
                if h is None:  # a lost status: states by receive time
                    if topic in SENSOR_TRIGGERS:
                        continue
                    times = [inputs[j].log_time for j in lst[cursor[topic]:]]
                    feed(topic, cursor[topic] + bisect.bisect_right(times, inputs[i].log_time))
                    continue
                ps = positions.get((topic, h[topic]), [])
                p = next((p for p in ps if p >= cursor[topic] - 1), None)
                if p is not None:  # else: held already, none yet, a step's own, or lost
                    feed(topic, p + 1)
            out.append(inputs[i])
        out.extend(inputs[j] for j in pending)
        for topic, lst in per_topic.items():
            if topic in SENSOR_TRIGGERS:
                self.skipped += len(lst) - cursor[topic]
            else:
                feed(topic, len(lst))
        return out


def controller(overrides: list[str] | None = None, config: str | None = None,
               recorded: bool = True) -> ControllerTarget:
    return ControllerTarget(overrides, config, recorded)


def _status_steps(lf: LogFile, decode: Callable[[LogMessage], Message],
                  by_key: dict[tuple[str, int], int]) -> tuple[
                      list[int | None], list[dict[str, int] | None], set[int], set[tuple[str, int]]]:
    """The logged statuses in order: per step the index of the input that triggered it (None:
    a status lost before the recorder, a gap in its sequence), the held states it names, the
    inputs named, and the (topic, seq) of every lines and wrench some step ran with held."""
    steps: list[int | None] = []
    states: list[dict[str, int] | None] = []
    named: set[int] = set()
    held: set[tuple[str, int]] = set()
    prev_seq: int | None = None
    for m in lf.ordered(topics=["controller/status"]):
        if prev_seq is not None and m.sequence > prev_seq + 1:
            steps.extend([None] * (m.sequence - prev_seq - 1))
            states.extend([None] * (m.sequence - prev_seq - 1))
        prev_seq = max(m.sequence, prev_seq or 0)
        st: Any = decode(m)
        held.add(("vision/lines", int(st.lines_seq)))
        held.add(("force/wrench", int(st.wrench_seq)))
        topic = TRIGGER_TOPICS.get(st.trigger)
        i = by_key.get((topic, st.input_seq)) if topic else None
        if i is not None and i not in named:
            named.add(i)
            steps.append(i)
            states.append({t: int(getattr(st, f)) for t, f in HELD_STATE_FIELDS.items()})
    return steps, states, named, held


def _fill_lost_steps(steps: list[int | None], inputs: list[LogMessage],
                     by_key: dict[tuple[str, int], int], named: set[int]) -> None:
    """A lost status's step ran on some trigger no status names, received between the triggers
    of the steps around it: take the earliest such (in place; ``named`` grows)."""
    free = sorted(i for i in by_key.values() if i not in named)
    for k, i in enumerate(steps):
        if i is not None:
            continue
        lo = max((inputs[j].log_time for j in steps[:k] if j is not None), default=-1)
        hi = next((inputs[j].log_time for j in steps[k + 1:] if j is not None), 1 << 63)
        pick = next((f for f in free if lo <= inputs[f].log_time <= hi), None)
        if pick is not None:
            free.remove(pick)
            named.add(pick)
        steps[k] = pick


def _interleave(inputs: list[LogMessage], steps: list[int], after_step: dict[int, list[int]],
                triggers: set[int]) -> list[LogMessage]:
    """The feed: each step's trigger (and the no-op triggers after it), with the held inputs
    placed as the service's loop passes drained them.

    The loop drains lines before wrench before the held inputs, so a step whose trigger was
    received before the previous step's was pending in the same pass. In such a pass (the
    service was starved) the held inputs received since the pass before come after its steps;
    in a one-step pass, before it."""
    out: list[LogMessage] = []
    cursor = 0

    def upto(limit_log_time: int) -> None:
        nonlocal cursor
        while cursor < len(inputs) and inputs[cursor].log_time <= limit_log_time:
            if cursor not in triggers:
                out.append(inputs[cursor])
            cursor += 1

    passes: list[list[int]] = []
    cur_max = -1
    for k, i in enumerate(steps):
        a = inputs[i].log_time
        if passes and a <= cur_max:
            passes[-1].append(k)
        else:
            passes.append([k])
        cur_max = max(cur_max, a)
    for ks in passes:
        if len(ks) == 1:
            upto(inputs[steps[ks[0]]].log_time)
        for k in ks:
            out.append(inputs[steps[k]])
            out.extend(inputs[j] for j in after_step.get(k, []))
        upto(max(inputs[steps[k]].log_time for k in ks))
    upto(1 << 63)
    return out
