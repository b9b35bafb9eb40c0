"""Fault injection on the real distributed sim stack (``tdacm up`` tests/safety/stacks/sim-safety.yaml).

Two faults on one stack start (the full table is benchmarks/faults.py): NaN in a wrench, and
SIGKILL of vision (restarted by the launcher); and on a second stack, with the arm pushing on
the wall, a frozen camera stream, which must end in RETREAT off the wall, then HOLD, and then,
pushing again, a SIGKILL of the supervisor itself (fail closed: the actuators hold on its
silence, the launcher restarts it latched, motion resumes only after the reset), and last, pushing
again, a SIGKILL of the router that every onboard process is a client of (the aircraft router's
part: with the bus gone, the sim's actuators and the controller hold on their own deadlines,
read from their logs since nothing can be observed on the bus); then the launcher restarts the
router, every client reconnects, the supervisor's fresh state is a latched HOLD (it tripped on
the silence), nothing moves until the operator's reset, and the reset closes the loop again.
Asserted:
the safe command came after the fault and before the contact force exceeded its limit; the
decision stays latched; the loop resumes only after the operator's RESET_SAFETY. No timing
asserts (thresholds relaxed for a loaded CI box).
"""

from __future__ import annotations

import os
import re
import signal
import time
from datetime import datetime
from pathlib import Path

import pytest

from schemas import force_pb2
from tdacm.safety import RESTARTED, SAFETY_DEADLINE_S, SUPERVISOR_PERIOD_S
from tests.safety.faultstack import (
    OK,
    RETREAT,
    FaultStack,
    Outcome,
    measure,
    measure_supervisor_kill,
)

FORCE_LIMIT_N = 15.0
RECEIPT_SKEW_MS = 20.0  # two clients of one router receive one sample this far apart at most
RELAXED = {"TDACM_WRENCH_TIMEOUT": "0.2", "TDACM_LINES_TIMEOUT": "1.0",
           "TDACM_VEHICLE_TIMEOUT": "0.5"}


def _check(o: Outcome) -> None:
    assert o.detect_ms is not None and o.detect_ms >= 0, o
    assert o.safe_cmd_ms is not None and o.safe_cmd_ms >= 0, o  # after the fault
    assert o.force_before_safe_N < FORCE_LIMIT_N, o             # before the force limit
    assert o.peak_force_N < FORCE_LIMIT_N, o
    # a message of its own: pytest shortens the repr of an Outcome in the middle, where the
    # detail is
    assert o.resumed_only_after_reset, f"{o.fault} resumed without the operator: {o.resume_detail}"


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_nan_wrench_and_vision_kill_on_the_sim_stack(tmp_path: Path) -> None:
    stack = FaultStack("sim-safety.yaml", {**RELAXED, "TDACM_REC_OUT": str(tmp_path / "r.mcap")})
    try:
        bus = stack.connect()
        stack.wait_ok(240)

        # NaN in a wrench (a rogue or broken publisher): latched HOLD
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns, w.header.frame_id = time.time_ns(), "ft"
        w.wrench.linear.x = float("nan")
        t_fault = time.monotonic()
        bus.publish("force/wrench", w)
        o = measure(stack, "nan_wrench", t_fault, expect="invalid force/wrench")
        _check(o)
        assert any("invalid force/wrench" in r for r in o.reasons), o
        t_reset = time.monotonic()
        stack.reset()
        t_ok, _ = stack.wait_state(lambda m: m.level == OK and not m.latched, t_reset, 30)
        assert t_ok > t_reset

        # SIGKILL of vision: lines go stale (and its token goes away)
        t_fault = time.monotonic()
        os.kill(stack.pid_of("vision"), signal.SIGKILL)
        o = measure(stack, "sigkill_vision", t_fault, stale_topic="vision/lines",
                    threshold_s=float(RELAXED["TDACM_LINES_TIMEOUT"]), expect="vision")
        _check(o)
        assert any("vision" in r for r in o.reasons), o
        t_refused = time.monotonic()
        stack.reset()  # refused while vision is down
        m = stack.wait_state(lambda m: any("reset refused" in r for r in m.reasons), t_refused, 30)[1]
        assert m.latched and m.level != OK
        # the launcher restarts vision (restart: on-failure); OK only once the operator resets
        stack.recover(timeout_s=180)
        # (until the lines are older than their timeout the supervisor rightly says OK)
        t_det = t_fault + o.detect_ms * 1e-3
        oks = [t for t, m in stack.log.get("safety/state", t_det) if m.level == OK]
        assert oks and oks[0] > t_refused, "OK came back without the operator"
    finally:
        stack.close()


@pytest.mark.slow
@pytest.mark.timeout(600)  # four faults on one stack, the last a router restart
def test_trip_in_contact_retreats_off_the_wall_then_holds(tmp_path: Path) -> None:
    """The arm pushing at 2.5 N (the reference's hold scenario) when the camera stream freezes
    (vision SIGSTOPped: its token stays, its lines stop): the supervisor must RETREAT, the UAV
    back off along the wall normal until the probe is off the wall, then HOLD, latched; after
    the operator's reset the loop closes on the wall again."""
    # The controller holds its vision feedback on the frozen features past 300 ms and keeps
    # the force loop, so it still pushes when the supervisor trips at 1 s: servoing 0.8 s on
    # the frozen image wound the vision loop up until it lifted the probe (one CI run of
    # 2026-12-15, before vision_hold_s: 2.5 N to 0 in the 150 ms before the trip, HOLD).
    stack = FaultStack("sim-safety.yaml", {**RELAXED, "TDACM_SCENARIO": "hold",
                                           "TDACM_REC_OUT": str(tmp_path / "r.mcap")})
    try:
        stack.connect()
        stack.wait_ok(240)
        stack.wait_contact(min_force_N=1.0, hold_s=1.0, timeout_s=120)

        vision = stack.pid_of("vision")
        t_fault = time.monotonic()
        os.kill(vision, signal.SIGSTOP)
        try:
            o = measure(stack, "frozen_camera_in_contact", t_fault, stale_topic="vision/lines",
                        threshold_s=float(RELAXED["TDACM_LINES_TIMEOUT"]),
                        expect="vision/lines")
        finally:
            os.kill(vision, signal.SIGCONT)
        _check(o)
        assert o.force_at_fault_N > 1.0, o                  # it was pushing
        assert o.level == "RETREAT", o
        assert o.retreat_off_ms is not None, o                      # the probe left the wall
        assert o.retreat_end == "retreat done: out of contact", o   # not by the time limit
        assert o.retreat_end_ms is not None, o
        # the retreat moved the UAV off the wall: along -y (the wall's normal, free side)
        t_trip, st = stack.wait_state(lambda m: m.level == RETREAT, t_fault, 5)
        assert st.retreat_direction.y < -0.99, st
        held = [m for t, m in stack.log.get("controller/status", t_fault) if t < t_trip
                and m.vision_held]
        assert held and all(m.mode == "contact" for m in held), held[:3]  # pushing on, held
        truth = [m for t, m in stack.log.get("sim/truth", t_fault + 1e-3 * o.retreat_end_ms)]
        assert truth and max(m.normal_force for m in truth[:20]) < 0.5, truth[:3]

        # latched until the operator: then the loop closes on the wall again
        stack.recover(timeout_s=60)
        stack.wait_contact(min_force_N=1.0, hold_s=0.5, timeout_s=60)
        _supervisor_sigkill_in_contact(stack)
        t_kill = _router_sigkill_in_contact(stack)
        _router_restarted(stack, t_kill)
    finally:
        stack.close()


def _supervisor_sigkill_in_contact(stack: FaultStack) -> None:
    """Pushing on the wall, the supervisor is SIGKILLed: vehicle/cmd and arm/cmd hold once its
    last safety/state is older than the deadline, nothing moves while it is down, the launcher
    restarts it latched (supervisor_restarted), and only the operator's reset resumes the loop."""
    pid = stack.pid_of("safety")
    t_fault = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    k = measure_supervisor_kill(stack, t_fault, SAFETY_DEADLINE_S)
    print(k.as_dict())  # shown with pytest -s
    assert k.force_at_fault_N > 1.0, k                        # it was pushing
    assert k.safe_cmd_ms is not None and k.arm_hold_ms is not None, k
    # not before it: the deadline runs from each actuator's own receipt of the last state, a
    # few ms before or after the observer's (RECEIPT_SKEW_MS), never a supervisor period early
    assert k.after_deadline_ms is not None and k.after_deadline_ms >= -RECEIPT_SKEW_MS, k
    assert k.moving_after_safe == 0, k
    assert k.peak_force_N < FORCE_LIMIT_N, k
    assert k.back_ms is not None and k.back_latched and k.back_level == "HOLD", k
    assert any(r.startswith(RESTARTED) for r in k.back_reasons), k
    assert "restarting safety (#1)" in stack.output()
    t_reset, _ = stack.recover(timeout_s=60)
    stack.wait_contact(min_force_N=1.0, hold_s=0.5, timeout_s=60)  # pushing again
    # (before the safe command the controller still moved: the deadline had not passed)
    resumed = [t for t, m in stack.log.get("vehicle/cmd", t_fault + k.safe_cmd_ms * 1e-3)
               if not m.hold]
    assert resumed and resumed[0] > t_reset, (resumed[:3], t_reset)


# a SafetyGate's log line, as tdacm up prefixes it: "sim  | 2026-12-22 03:48:49,258 WARNING
# [sim] tdacm.sim: HOLD: safety/state stale: 301 ms > 300 ms (deadline 300 ms)"
_GATE_HOLD = re.compile(r"^(\S+)\s*\| (\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) WARNING .*?"
                        r"HOLD: (?:safety/state stale|no safety/state)", re.M)


def _router_sigkill_in_contact(stack: FaultStack) -> float:
    """Pushing on the wall, the router dies: no safety/state can arrive, so each actuator's own
    gate must hold once its last one is older than the deadline (the sim's UAV and tendons, the
    controller's commands). The bus is gone with the router, so the holds are read from the
    services' logs (their wall-clock stamps, as the kill's)."""
    stack.wait_contact(min_force_N=1.0, hold_s=0.5, timeout_s=60)
    router = stack.pid_of("router")
    seen = len(stack.launcher.output())
    t_kill, t_kill_mono = time.time(), time.monotonic()
    os.kill(router, signal.SIGKILL)
    holds: dict[str, float] = {}
    deadline = time.monotonic() + 10 * SAFETY_DEADLINE_S + 5.0
    while time.monotonic() < deadline and not {"sim", "controller"} <= holds.keys():
        for name, stamp in _GATE_HOLD.findall(stack.launcher.output()[seen:]):
            t = datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S,%f").timestamp()  # local, as logged
            holds.setdefault(name, t - t_kill)
        time.sleep(0.1)
    print({"fault": "router_sigkill_in_contact", "hold_after_kill_s": holds})  # pytest -s
    assert {"sim", "controller"} <= holds.keys(), stack.output()
    for name, lag in holds.items():
        # the deadline runs from the last state received, one supervisor period (more on a
        # stalled box) before the kill: a hold much sooner would be a gate that does not wait
        # its deadline. No upper bound (a loaded box; the lag is in docs/safety.md's table)
        assert lag >= SAFETY_DEADLINE_S - 2 * SUPERVISOR_PERIOD_S, (name, lag)
    return t_kill_mono


IN_FLIGHT_S = 0.05
"""s after the router's SIGKILL within which a command the observer receives was sent before."""


def _router_restarted(stack: FaultStack, t_kill: float) -> None:
    """The launcher restarts the router (``restart: always``) and every client reconnects by
    itself (the observer too). The supervisor, cut off from its inputs, tripped on their silence
    and their lost tokens, so its first state on the new router is latched: the actuators, held
    by their gates while the bus was gone, stay held on that fresh HOLD, and only the operator's
    reset brings the loop back onto the wall."""
    t_back, back = stack.wait_state(lambda m: True, t_kill + 0.5, 90)
    print({"fault": "router_restart", "state_back_s": round(t_back - t_kill, 2),
           "level": back.level, "reasons": list(back.reasons)})  # pytest -s
    assert "restarting router (#1)" in stack.output()
    assert back.level != OK and back.latched, back
    time.sleep(2.0)  # the reconnected actuators obey that fresh HOLD: nothing moves meanwhile
    t_reset, _ = stack.recover(timeout_s=90)
    # a command the observer takes from its session's queue within IN_FLIGHT_S of the kill was
    # published before it (a new router is not up that soon: the launcher polls every 50 ms,
    # then starts a process); on a loaded box such a command arrived 4 ms after the kill
    moving = [t for t, m in stack.log.get("vehicle/cmd", t_kill + IN_FLIGHT_S) if not m.hold]
    assert moving == [] or min(moving) > t_reset, (moving[:3], t_reset)
    assert stack.log.get("vehicle/cmd", t_back), "no command after the router came back"
    stack.wait_contact(min_force_N=1.0, hold_s=0.5, timeout_s=60)  # pushing again
    moving = [t for t, m in stack.log.get("vehicle/cmd", t_reset) if not m.hold]
    assert moving, "the loop did not resume after the reset"
