"""A real distributed stack under ``tdacm up`` plus a bus observer that times faults.

Used by tests/safety/test_safety_faults.py (a few faults, order-only asserts) and by
benchmarks/faults.py (the full table). Times are the observer's ``time.monotonic()`` at receipt
of each sample, so "time to the safe command" is what a bus client sees. The observer's callbacks
run in the session's network thread, one after another, so the receipt times of two topics are in
the order the samples arrived (see ``FaultStack.connect``).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil
import zenoh

from schemas import arm_pb2, safety_pb2
from schemas.registry import type_for_topic
from services.runtime.bus import decode, key
from tests.support.bus import Bus
from tests.support.procs import Proc, free_port, tdacm_argv

STACKS = Path(__file__).resolve().parent / "stacks"
OK, HOLD, RETREAT = (safety_pb2.SafetyState.OK, safety_pb2.SafetyState.HOLD,
                     safety_pb2.SafetyState.RETREAT)


@dataclass
class Log:
    """(rx monotonic s, message) per topic, appended from Zenoh threads."""

    items: dict[str, list[tuple[float, Any]]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, topic: str, t: float, msg: Any) -> None:
        with self.lock:
            self.items.setdefault(topic, []).append((t, msg))

    def get(self, topic: str, since: float = 0.0) -> list[tuple[float, Any]]:
        with self.lock:
            return [(t, m) for t, m in self.items.get(topic, []) if t >= since]

    def trim(self, before: float) -> None:
        with self.lock:
            for k in self.items:
                self.items[k] = [(t, m) for t, m in self.items[k] if t >= before]


WATCHED = {t: type_for_topic(t) for t in (
    "safety/state", "vehicle/cmd", "arm/cmd", "sim/truth", "vision/lines", "force/wrench",
    "health/recorder", "controller/status")}


class FaultStack:
    """``tdacm up <compose>`` on a free port; ``.bus`` a client; ``.log`` what it saw."""

    def __init__(self, compose: str, env: dict[str, str] | None = None,
                 watch: tuple[str, ...] = tuple(WATCHED)) -> None:
        """``watch``: the topics logged (decoded and kept in memory); a long run logs only the
        low-rate ones, as each 1 kHz stream watched here costs the box a tenth of a core."""
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.env = {"TDACM_PORT": str(self.port), "TDACM_PYTHON": os.sys.executable,
                    "RERUN_ANALYTICS": "0", **(env or {})}
        self.launcher = Proc(tdacm_argv("up", str(STACKS / compose)), env=self.env)
        self.bus: Bus | None = None
        self.log = Log()
        self.watch = watch
        self._subs: list[Any] = []

    def connect(self, timeout_s: float = 60.0) -> Bus:
        deadline = time.monotonic() + timeout_s
        while self.bus is None:
            try:
                self.bus = Bus(self.endpoint)
            except Exception:
                if time.monotonic() > deadline or not self.launcher.alive():
                    raise RuntimeError(f"stack did not come up:\n{self.output()}") from None
                time.sleep(0.5)
        for topic in self.watch:
            # indirect=False: zenoh-python runs a plain callable in a Python thread of its own per
            # subscriber, so two topics' receipt times would follow the GIL's handoffs between
            # those threads, not the arrival order (most likely why a CI run logged a command the
            # controller had sent before its acknowledging status as received after it)
            self._subs.append(self.bus.session.declare_subscriber(
                key("acm1", topic),
                zenoh.handlers.Callback(self._on(topic, WATCHED[topic]), indirect=False)))
        return self.bus

    def _on(self, topic: str, t: Any) -> Any:
        def cb(sample: Any) -> None:
            rx = time.monotonic()
            try:
                msg = decode(t, sample.payload.to_bytes(), str(sample.encoding))
            except Exception:
                return
            self.log.add(topic, rx, msg)
        return cb

    def output(self) -> str:
        return self.launcher.output()[-6000:]

    def wait_state(self, pred: Any, since: float, timeout_s: float) -> tuple[float, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t, m in self.log.get("safety/state", since):
                if pred(m):
                    return t, m
            if not self.launcher.alive():
                break
            time.sleep(0.02)
        last = self.log.get("safety/state")[-1:]
        raise TimeoutError(f"no matching safety/state in {timeout_s} s; last: {last}\n"
                           f"{self.output()}")

    def wait_contact(self, min_force_N: float = 1.0, hold_s: float = 0.5,
                     timeout_s: float = 60.0) -> float:
        """Wait until the probe has pushed (``sim/truth`` normal force >= ``min_force_N``) for
        ``hold_s`` without a break, from now on; returns the time it had. Needs ``sim/truth``
        watched."""
        t_call = time.monotonic()
        deadline = t_call + timeout_s
        since: float | None = None
        seen = 0
        while time.monotonic() < deadline and self.launcher.alive():
            truth = self.log.get("sim/truth", t_call)
            for t, m in truth[seen:]:
                since = (since or t) if m.normal_force >= min_force_N else None
                if since is not None and t - since >= hold_s:
                    return t
            seen = len(truth)
            time.sleep(0.05)
        last = self.log.get("sim/truth")[-1:]
        raise TimeoutError(f"no contact >= {min_force_N} N for {hold_s} s in {timeout_s} s; "
                           f"last truth {last}\n{self.output()}")

    def latched_state(self) -> Any | None:
        """The newest ``safety/state`` if it is latched (a trip not reset yet), else None."""
        last = self.log.get("safety/state")[-1:]
        return last[0][1] if last and last[0][1].latched else None

    def recover(self, timeout_s: float = 120.0, per_try_s: float = 2.0,
                source: str = "test") -> tuple[float, float]:
        """Operator resets, one every ``per_try_s`` (the supervisor refuses them while a cause is
        active), until it says OK; returns (time of the accepted reset, time of the OK)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            t = time.monotonic()
            self.reset(source)
            try:
                t_ok, _ = self.wait_state(lambda m: m.level == OK and not m.latched, t, per_try_s)
                return t, t_ok
            except TimeoutError:
                continue
        raise TimeoutError(f"the stack did not recover in {timeout_s} s\n{self.output()}")

    def in_contact(self, *, budget_s: float = 180.0, tries: int | None = None,
                   contact_timeout_s: float = 20.0, recover_s: float = 120.0,
                   per_try_s: float = 1.5, source: str = "benchmark"
                   ) -> tuple[bool, list[list[str]]]:
        """Push until the supervisor is OK (unlatched) and the probe has pushed (>= 1 N) for
        1 s: (True, the reasons of every trip on the way, each reset); (False, ...) after
        ``budget_s`` or ``tries`` attempts of at most ``contact_timeout_s`` each. Trips on the
        way are not caused by a fault (a loaded box): each is reset (:meth:`recover`)."""
        trips: list[list[str]] = []
        deadline = time.monotonic() + budget_s
        n = 0
        while time.monotonic() < deadline and (tries is None or n < tries):
            n += 1
            tripped = self.latched_state()
            if tripped is not None:
                trips.append(list(tripped.reasons))
                self.recover(recover_s, per_try_s=per_try_s, source=source)
            try:
                self.wait_contact(min_force_N=1.0, hold_s=1.0, timeout_s=contact_timeout_s)
            except TimeoutError:
                continue
            if self.log.get("safety/state") and self.latched_state() is None:
                return True, trips
        return False, trips

    def wait_ok(self, timeout_s: float = 120.0) -> float:
        t, _ = self.wait_state(lambda m: m.level == OK and not m.latched, 0.0, timeout_s)
        return t

    def pid_of(self, service: str) -> int:
        """Pid of the child running ``tdacm run <service>``."""
        for p in psutil.Process(self.launcher.pid).children(recursive=True):
            try:
                cmd = p.cmdline()
            except psutil.Error:
                continue
            if ("run" in cmd and cmd[cmd.index("run") + 1:cmd.index("run") + 2] == [service]
                    and "python" in os.path.basename(cmd[0])):
                return p.pid
        raise LookupError(f"no child runs {service}")

    def reset(self, source: str = "test") -> None:
        assert self.bus is not None
        op = safety_pb2.OperatorCommand(action=safety_pb2.OperatorCommand.RESET_SAFETY,
                                        source=source)
        op.header.stamp_ns = time.time_ns()
        self.bus.publish("operator/cmd", op)

    def close(self) -> int:
        for s in self._subs:
            s.undeclare()
        if self.bus is not None:
            self.bus.close()
        return self.launcher.stop(timeout_s=15.0)


def http_get(port: int, path: str) -> str:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
        return str(r.read().decode())


@dataclass
class Outcome:
    """One fault, measured on the bus (times in ms from the fault unless said otherwise)."""

    fault: str
    detect_ms: float | None          # first latched safety/state
    safe_cmd_ms: float | None        # first safe vehicle/cmd (hold, or retreat velocity)
    arm_hold_ms: float | None        # first arm/cmd HOLD
    after_threshold_ms: float | None  # safe command minus (last good sample + threshold)
    peak_force_N: float              # max sim/truth normal_force from the fault on
    force_before_safe_N: float       # max normal_force until the safe command
    level: str
    reasons: list[str]
    resumed_only_after_reset: bool | None
    held_before_fault: bool = False  # the controller was already holding (its own timeouts)
    other_trip_first: list[str] = field(default_factory=list)  # an earlier, unrelated trip
    data_lost: Any = ""
    resume_detail: str = ""          # what counted as resuming, when something did
    force_at_fault_N: float = 0.0    # sim/truth normal force when the fault was injected
    retreat_off_ms: float | None = None  # RETREAT only: the force first under the threshold
    retreat_end: str = ""            # RETREAT only: the reason it ended (to HOLD)
    retreat_end_ms: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {k: (round(v, 1) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def _ms_from(t_fault: float, t: float | None) -> float | None:
    """``t`` (monotonic s) in ms after ``t_fault``; None stays None."""
    return None if t is None else (t - t_fault) * 1e3


def _resumed(stack: FaultStack, t_fault: float, t_det: float, t_safe: float | None,
             retreat: bool, retreating: Callable[[Any], bool]) -> tuple[bool, str]:
    """Whether nothing resumed after the trip (no moving command, no OK) and, if something
    did, what and when (ms from ``t_fault``)."""
    # nothing returns to OK or a moving command without the operator's reset once the
    # controller has handled the trip (its status with trigger "safety"). Commands it computed
    # from inputs queued before that may still come out after the supervisor's own takeover
    # hold; on a loaded box they do, when the controller was holding on its own timeouts.
    acks = [(t, m) for t, m in stack.log.get("controller/status", t_det)
            if m.trigger == "safety"]
    t_ack = acks[0][0] if acks else None
    t_from = max([t for t in (t_safe, t_ack) if t is not None], default=t_det)
    moving = [(t, m) for t, m in stack.log.get("vehicle/cmd", t_from)
              if not m.hold and not (retreat and retreating(m))]
    oks = [t for t, m in stack.log.get("safety/state", t_det) if m.level == OK]
    detail = ""
    if moving or oks:
        # the stamps are those of the inputs each output was computed from (wall clock): a
        # moving command stamped before the ack's input was computed before the trip
        ack_ns = acks[0][1].header.stamp_ns if acks else None
        stamps = [None if ack_ns is None else round((m.header.stamp_ns - ack_ns) * 1e-6, 1)
                  for _, m in moving[:3]]
        detail = (f"moving vehicle/cmd at "
                  f"{[round(_ms_from(t_fault, t) or 0, 1) for t, _ in moving[:3]]} ms "
                  f"(input stamps {stamps} ms from the ack's), "
                  f"controller ack at {_ms_from(t_fault, t_ack)} ms, "
                  f"OK at {[round(_ms_from(t_fault, t) or 0, 1) for t in oks[:3]]} ms")
    return not moving and not oks, detail


def _retreat_end(stack: FaultStack, truth: list, t_fault: float, t_det: float,
                 contact_threshold_N: float) -> tuple[float | None, str, float | None]:
    """After a RETREAT trip: when contact was lost (normal force under the threshold, N) and
    when and why the retreat ended, ms from ``t_fault``."""
    off = [t for t, m in truth if t >= t_det and m.normal_force < contact_threshold_N]
    off_ms = _ms_from(t_fault, off[0] if off else None)
    ends = [(t, m) for t, m in stack.log.get("safety/state", t_det)
            if m.level != RETREAT and m.latched]
    if not ends:
        return off_ms, "", None
    end = next((r for r in ends[0][1].reasons if r.startswith("retreat")), "")
    return off_ms, end, _ms_from(t_fault, ends[0][0])


def measure(stack: FaultStack, fault: str, t_fault: float, *, stale_topic: str | None = None,
            threshold_s: float | None = None, window_s: float = 10.0,
            check_resume: bool = True, expect: str | None = None,
            contact_threshold_N: float = 0.5) -> Outcome:
    """Wait for the trip after ``t_fault`` (whose reasons mention ``expect``) and read the safe
    commands that followed it, the contact force and whether anything resumed."""
    _, first = stack.wait_state(lambda m: m.latched, t_fault, window_s)
    t_det, st = stack.wait_state(
        lambda m: m.latched and (expect is None or any(expect in r for r in m.reasons)),
        t_fault, window_s)
    other = [] if expect is None or any(expect in r for r in first.reasons) else list(
        first.reasons)
    time.sleep(0.5)
    if st.level == RETREAT:  # the retreat ends (HOLD) once out of contact, or by retreat_max_s
        with contextlib.suppress(TimeoutError):
            stack.wait_state(lambda m: m.latched and m.level != RETREAT, t_det, 3.0)
    held_before = any(m.hold for t, m in stack.log.get("vehicle/cmd", t_fault - 0.5)
                      if t < t_fault)
    d = st.retreat_direction
    d_w = (d.x, d.y, d.z)

    def retreating(m: Any) -> bool:  # a velocity along the supervisor's retreat direction
        v = (m.velocity.x, m.velocity.y, m.velocity.z)
        n = sum(c * c for c in v) ** 0.5
        return n > 1e-6 and sum(a * b for a, b in zip(v, d_w, strict=True)) > 0.95 * n

    safe = [t for t, m in stack.log.get("vehicle/cmd", t_det)
            if m.hold or (st.level == RETREAT and retreating(m))]
    arm = [t for t, m in stack.log.get("arm/cmd", t_det) if m.mode == arm_pb2.ArmCommand.HOLD]
    t_safe = safe[0] if safe else None
    after = None
    if stale_topic is not None and threshold_s is not None:
        before = [t for t, _ in stack.log.get(stale_topic) if t <= t_fault]
        if before:
            after = ((t_det if t_safe is None else t_safe) - (before[-1] + threshold_s)) * 1e3
    truth = stack.log.get("sim/truth", t_fault)
    forces = [m.normal_force for _, m in truth]
    until = [m.normal_force for t, m in truth if t_safe is None or t <= t_safe]

    def ms(t: float | None) -> float | None:
        return None if t is None else (t - t_fault) * 1e3

    resumed, detail = (_resumed(stack, t_fault, t_det, t_safe, st.level == RETREAT, retreating)
                       if check_resume else (None, ""))

    at_fault = [m.normal_force for t, m in stack.log.get("sim/truth", t_fault - 0.1)
                if t <= t_fault]
    off_ms, end, end_ms = (_retreat_end(stack, truth, t_fault, t_det, contact_threshold_N)
                           if st.level == RETREAT else (None, "", None))
    return Outcome(fault, ms(t_det), ms(t_safe), ms(arm[0] if arm else None), after,
                   max(forces, default=0.0), max(until, default=0.0),
                   safety_pb2.SafetyState.Level.Name(st.level), list(st.reasons),
                   resumed, held_before, other, resume_detail=detail,
                   force_at_fault_N=at_fault[-1] if at_fault else 0.0, retreat_off_ms=off_ms,
                   retreat_end=end, retreat_end_ms=end_ms)


@dataclass
class SupervisorKill:
    """The supervisor SIGKILLed (times in ms from the kill): the actuators must hold by the
    freshness deadline of ``safety/state`` (fail closed), stay held while it is down and after
    it is back (latched, ``supervisor_restarted``), and move again only after the reset."""

    fault: str
    last_state_ms: float | None       # the killed supervisor's last safety/state (~ <= 0)
    safe_cmd_ms: float | None         # first vehicle/cmd hold after the kill
    arm_hold_ms: float | None         # first arm/cmd HOLD after the kill
    after_deadline_ms: float | None   # safe command minus (last safety/state + deadline)
    moving_after_safe: int            # moving vehicle/cmd after the safe one, before the reset
    back_ms: float | None             # first safety/state of the restarted supervisor
    back_level: str
    back_latched: bool
    back_reasons: list[str]
    peak_force_N: float               # sim/truth normal force from the kill to the reset
    force_at_fault_N: float

    def as_dict(self) -> dict[str, Any]:
        return {k: (round(v, 1) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def measure_supervisor_kill(stack: FaultStack, t_fault: float, deadline_s: float,
                            back_timeout_s: float = 60.0) -> SupervisorKill:
    """After ``t_fault`` (the SIGKILL, taken right before ``os.kill``): wait for the restarted
    supervisor's first state and read what the actuators were told meanwhile. The caller resets
    afterwards. The last state of the killed one is the last the observer received up to 0.2 s
    after the kill: one in flight at the kill reaches the actuators too, and their deadline
    runs from it."""
    # (the launcher restarts it after 0.5 s at the earliest: a state after 0.2 s is the new one)
    before = [t for t, _ in stack.log.get("safety/state", t_fault - 2.0) if t <= t_fault + 0.2]
    t_back, back = stack.wait_state(lambda m: True, t_fault + 0.2, back_timeout_s)
    time.sleep(0.5)  # the restarted one's state reaches every actuator
    t_end = time.monotonic()
    holds = [t for t, m in stack.log.get("vehicle/cmd", t_fault) if m.hold and t <= t_end]
    arm = [t for t, m in stack.log.get("arm/cmd", t_fault)
           if m.mode == arm_pb2.ArmCommand.HOLD and t <= t_end]
    t_safe = holds[0] if holds else None
    moving = [t for t, m in stack.log.get("vehicle/cmd", t_safe or t_end)
              if not m.hold and t <= t_end]
    truth = [m.normal_force for t, m in stack.log.get("sim/truth", t_fault) if t <= t_end]
    at = [m.normal_force for t, m in stack.log.get("sim/truth", t_fault - 0.1) if t <= t_fault]

    def ms(t: float | None) -> float | None:
        return None if t is None else (t - t_fault) * 1e3

    after = (None if t_safe is None or not before
             else (t_safe - (before[-1] + deadline_s)) * 1e3)
    return SupervisorKill(
        "supervisor_sigkill_in_contact", ms(before[-1]) if before else None, ms(t_safe),
        ms(arm[0] if arm else None), after, len(moving), ms(t_back),
        safety_pb2.SafetyState.Level.Name(back.level), back.latched, list(back.reasons),
        max(truth, default=0.0), at[-1] if at else 0.0)
