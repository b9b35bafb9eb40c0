"""The safety service as a real process on a real router: trips, latching, reset, takeover.

The test plays the sensors (its own publishers with real stamps) and holds a liveliness token
named ``controller``; thresholds are relaxed for a loaded CI box (the logic at the default
thresholds is covered by test_safety_logic.py).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from schemas import arm_pb2, force_pb2, safety_pb2, vehicle_pb2, vision_pb2
from tests.support.bus import Bus
from tests.support.safety_state import next_state, reset

RELAXED = ("wrench_timeout_s=0.15", "vehicle_timeout_s=0.3", "lines_timeout_s=0.5",
           "silence_factor=4", "check_period_s=0.005", "publish_period_s=0.05")
WAIT_S = 30.0


class Sensors:
    """Wrench 200 Hz, vehicle 50 Hz, lines 20 Hz from a thread, stamped with wall time. The
    wrench and the lines carry a sensor's noise (the sim's 5 mN; 1e-5 of subpixel jitter): a
    stream of one exact value is a stuck sensor, and the supervisor trips on it."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.wrench_on = True
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        rng = np.random.default_rng(0)
        k = 0
        while not self.stop.is_set():
            now = time.time_ns()
            if self.wrench_on:
                w = force_pb2.WrenchStamped()
                w.header.stamp_ns, w.header.frame_id = now, "ft"
                w.wrench.linear.x = 0.1 + rng.normal(0.0, 0.005)
                self.bus.publish("force/wrench", w)
            if k % 4 == 0:
                v = vehicle_pb2.VehicleState(link_ok=True)
                v.header.stamp_ns = now
                v.pose.position.y, v.pose.position.z, v.pose.orientation.w = -0.6, 1.0, 1.0
                self.bus.publish("vehicle/state", v)
            if k % 10 == 0:
                m = vision_pb2.LineFeatures()
                m.header.stamp_ns = now
                ln = m.lines.add()
                ln.theta, ln.rho = 0.1 + rng.normal(0.0, 1e-5), 0.2 + rng.normal(0.0, 1e-5)
                self.bus.publish("vision/lines", m)
            k += 1
            time.sleep(0.005)


@pytest.mark.timeout(180)
def test_service_trips_latches_resets_and_takes_over(run_service, bus: Bus) -> None:
    token = bus.session.liveliness().declare_token("tdacm/acm1/@live/controller")
    sensors = Sensors(bus)
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    arm_cmds = bus.subscribe("arm/cmd", arm_pb2.ArmCommand)
    proc = run_service("safety", *RELAXED, "takeover_commands=true")
    try:
        OK, HOLD = safety_pb2.SafetyState.OK, safety_pb2.SafetyState.HOLD
        next_state(states, lambda m: m.level == OK, timeout=60)

        # NaN in a wrench: the runtime would drop it; the supervisor trips on it and latches
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns = time.time_ns()
        w.wrench.linear.z = float("nan")
        t_fault = time.monotonic()
        bus.publish("force/wrench", w)
        m = next_state(states, lambda m: m.latched)
        assert m.level == HOLD and any("invalid force/wrench" in r for r in m.reasons), m
        t_safe = time.monotonic()
        assert t_safe > t_fault
        time.sleep(0.5)  # good data again: still latched, nothing returns to OK by itself
        m = next_state(states, lambda m: True)
        assert m.latched and m.level == HOLD
        reset(bus)
        next_state(states, lambda m: m.level == OK and not m.latched)

        # malformed bytes on a watched input trip too
        bus.put_raw("force/wrench", b"\xff\xff\xff", "application/protobuf;tdacm.v1.WrenchStamped")
        m = next_state(states, lambda m: m.latched)
        assert any("malformed" in r for r in m.reasons), m
        reset(bus)
        next_state(states, lambda m: m.level == OK and not m.latched)

        # the wrench stream stops: stale (reset refused while it stays stale)
        sensors.wrench_on = False
        m = next_state(states, lambda m: m.latched)
        assert any("force/wrench" in r and ("stale" in r or "silent" in r) for r in m.reasons), m
        reset(bus)
        m = next_state(states, lambda m: any("reset refused" in r for r in m.reasons))
        assert m.latched
        sensors.wrench_on = True
        time.sleep(0.3)
        reset(bus)
        next_state(states, lambda m: m.level == OK and not m.latched)

        # the controller's token goes away: trip, and the supervisor holds the arm itself
        while not arm_cmds.empty():
            arm_cmds.get_nowait()
        token.undeclare()
        m = next_state(states, lambda m: m.latched)
        assert any("service controller lost" in r for r in m.reasons), m
        a = arm_cmds.get(timeout=WAIT_S)
        assert a.mode == arm_pb2.ArmCommand.HOLD
        assert proc.alive()
    finally:
        sensors.stop.set()
        sensors.thread.join()
    assert proc.stop() == 0, proc.output()[-3000:]


@pytest.mark.timeout(120)
def test_publishes_periodically_when_nothing_changes(run_service, bus: Bus) -> None:
    """The actuators hold on a safety/state older than 3 supervisor periods, so the supervisor
    must keep publishing its unchanged decision, also while a wrench stream keeps its loop busy
    (the periodic publish rides on the check timer, which the runtime's loop fires after each
    drain of the bounded input rings: nothing can starve it but a stalled process)."""
    token = bus.session.liveliness().declare_token("tdacm/acm1/@live/controller")
    sensors = Sensors(bus)
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    run_service("safety", *RELAXED[:-1], "publish_period_s=0.1")
    try:
        next_state(states, lambda m: m.level == safety_pb2.SafetyState.OK, timeout=60)
        while not states.empty():
            states.get_nowait()
        time.sleep(2.0)
        got = []
        while not states.empty():
            got.append(states.get_nowait())
    finally:
        sensors.stop.set()
        sensors.thread.join()
        token.undeclare()
    assert all(m.level == safety_pb2.SafetyState.OK and not m.latched for m in got), got[:3]
    # 20 in 2 s at 10 Hz; at least half of them on a loaded box (the rate itself is measured
    # in benchmarks/faults.py)
    assert len(got) >= 10, len(got)
    seqs = [m.header.seq for m in got]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


@pytest.mark.timeout(120)
def test_a_restarted_supervisor_starts_latched_until_the_operator_resets(run_service,
                                                                         bus: Bus) -> None:
    """TDACM_RESTART_COUNT > 0 (tdacm up restarted it): latched HOLD, supervisor_restarted,
    although every input and service is there and auto_arm is on; the reset clears it."""
    token = bus.session.liveliness().declare_token("tdacm/acm1/@live/controller")
    sensors = Sensors(bus)
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    proc = run_service("safety", *RELAXED, env={"TDACM_RESTART_COUNT": "1"})
    try:
        m = next_state(states, lambda m: True, timeout=60)
        assert m.latched and m.level == safety_pb2.SafetyState.HOLD, m
        assert any(r.startswith("supervisor_restarted") for r in m.reasons), m
        time.sleep(1.0)  # every input and the controller there: still latched
        while not states.empty():
            states.get_nowait()
        m = next_state(states, lambda m: True)
        assert m.latched and m.level == safety_pb2.SafetyState.HOLD, m
        reset(bus)
        next_state(states, lambda m: m.level == safety_pb2.SafetyState.OK and not m.latched)
    finally:
        sensors.stop.set()
        sensors.thread.join()
        token.undeclare()
    assert "restarted by the launcher" in proc.output()


@pytest.mark.timeout(180)
def test_buckling_guard_refuses_a_reference_past_the_chain_limit(run_service, bus: Bus) -> None:
    """plant_dynamics=full: controller/reference's f_dn 2.5 N (the paper's) against the
    seed_probe chain limit 1.085 N trips at once and a reset is refused while the reference
    asks for it; at 0.8 N the reset is accepted. NaN strain rates on arm/state trip too."""
    from schemas import controller_pb2

    token = bus.session.liveliness().declare_token("tdacm/acm1/@live/controller")
    sensors = Sensors(bus)
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    proc = run_service("safety", *RELAXED, "plant_dynamics=full", "model_preset=seed_probe")

    def reference(f_dn: float) -> None:
        r = controller_pb2.Reference(f_dn=f_dn)
        r.header.stamp_ns = time.time_ns()
        bus.publish("controller/reference", r)

    try:
        OK = safety_pb2.SafetyState.OK
        next_state(states, lambda m: m.level == OK, timeout=60)
        reference(2.5)
        m = next_state(states, lambda m: m.latched)
        assert m.level == safety_pb2.SafetyState.HOLD
        assert any(r.startswith("buckling: reference f_dn 2.50 N > 0.90 x chain limit 1.085 N")
                   for r in m.reasons), m
        reset(bus)
        m = next_state(states, lambda m: any("reset refused" in r for r in m.reasons))
        assert m.latched
        reference(0.8)
        time.sleep(0.3)
        reset(bus)
        next_state(states, lambda m: m.level == OK and not m.latched)

        a = arm_pb2.ArmState(q_dot=[0.0, float("nan"), 0.0, 0.0])
        a.header.stamp_ns = time.time_ns()
        bus.publish("arm/state", a)
        m = next_state(states, lambda m: m.latched)
        assert any("invalid arm/state" in r for r in m.reasons), m
    finally:
        sensors.stop.set()
        sensors.thread.join()
        token.undeclare()
    assert proc.stop() == 0, proc.output()[-3000:]


@pytest.mark.timeout(180)
def test_a_removed_service_fault_holds_until_the_operator_acknowledges_it(
        run_service, bus: Bus, zenoh_router: str) -> None:
    """An optional service trips the supervisor with a fault and then goes away for good: its
    fault stays (nothing clears it any more) and ``tdacm operator reset`` is refused, naming the
    way out; ``tdacm operator reset --ack-gone recorder`` is accepted. The same for the required
    controller is refused: it must come back."""
    import subprocess

    from schemas import runtime_pb2
    from tests.support.procs import REPO, tdacm_argv

    def cli(*args: str, code: int = 0) -> str:
        """``tdacm operator reset``: exit 0 when it took, 3 when the supervisor refused it."""
        res = subprocess.run(tdacm_argv("operator", "reset", "--connect", zenoh_router, *args),
                             capture_output=True, text=True, timeout=60, cwd=REPO)
        assert res.returncode == code, res.stdout + res.stderr
        return res.stdout

    token = bus.session.liveliness().declare_token("tdacm/acm1/@live/controller")
    rec = bus.session.liveliness().declare_token("tdacm/acm1/@live/recorder")
    sensors = Sensors(bus)
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    run_service("safety", *RELAXED)
    try:
        next_state(states, lambda m: m.level == safety_pb2.SafetyState.OK, timeout=60)
        h = runtime_pb2.Health(service="recorder")
        h.header.stamp_ns = time.time_ns()
        h.faults.add(name="handler_errors_repeated", active=True, detail="10 in 1.0 s")
        bus.publish("health/recorder", h)
        next_state(states, lambda m: m.latched and any("recorder fault" in r
                                                       for r in m.reasons))
        rec.undeclare()  # removed: no health will ever clear it
        out = cli(code=3)
        assert "(latched)" in out and "service recorder gone" in out, out
        assert "--ack-gone recorder" in out, out
        out = cli("--ack-gone", "controller", code=3)
        assert "(latched)" in out and "required service" in out, out
        out = cli("--ack-gone", "recorder")
        assert "safety/state: OK" in out, out
    finally:
        sensors.stop.set()
        sensors.thread.join()
        token.undeclare()
