"""The fail-closed gate's timing mechanics on a real bus (docs/safety.md, "Fail closed"): an
input's age counts from its receipt in the Zenoh callback, not from when the loop handled it, and
a SafetyGate's deadline is a timer of its own on the service loop: a service with no other
input and no timer notices the silence and holds, once per silence."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from schemas import force_pb2, runtime_pb2
from services.runtime.bus import Subscription
from tests.conftest import SafetyOk
from tests.support.bus import Bus
from tests.support.procs import Proc

GATE = str(Path(__file__).resolve().parent / "gate_service.py")
DEADLINE_S = 1.0  # generous: the stand-in supervisor's 50 Hz must never look stale on a loaded box


def test_an_input_is_as_old_as_its_receipt_not_its_handling(zenoh_router: str, bus: Bus) -> None:
    sub = Subscription(bus.session, "acm1", "test/rx", force_pb2.WrenchStamped, None, queue=1,
                       wakeup=None, stale_after_s=0.2, validate=None, check_finite=True,
                       polled=True)
    other = Bus(zenoh_router)
    try:
        deadline = time.monotonic() + 20.0
        while not sub.pending() and time.monotonic() < deadline:  # (not the first put: FACTS)
            other.publish("test/rx", force_pb2.WrenchStamped())
            time.sleep(0.05)
        assert sub.pending(), "nothing arrived"
        t_seen = time.monotonic()      # received by now, not handled yet
        time.sleep(0.3)                # a loop that lags behind its input
        assert sub.process() == 1
        assert sub.stats.last_rx_mono is not None and sub.stats.last_rx_mono <= t_seen
        assert sub.is_stale()          # 0.3 s old on arrival at the handler > 0.2 s
    finally:
        sub.undeclare()
        other.close()


def test_the_gate_holds_on_its_own_timer_once_per_silence(zenoh_router: str, bus: Bus) -> None:
    proc = Proc([sys.executable, GATE, "--set", f"zenoh.connect=['{zenoh_router}']",
                 "--set", "health_period_s=0.5", "--set", f"safety_deadline_s={DEADLINE_S}"])
    out = bus.subscribe("test/out", force_pb2.WrenchStamped)
    supervisor = SafetyOk(zenoh_router, rate_hz=50.0)
    try:
        # fresh: the gate clears safety_stale (so the state reached it) and fires no hold
        bus.wait_for("health/gate", runtime_pb2.Health,
                     lambda h: any(f.name == "safety_stale" and not f.active for f in h.faults)
                     and any(t.topic == "safety/state" and t.count >= 10 for t in h.topics),
                     timeout=60)
        assert out.empty(), out.get()
        for n in (1, 2):
            supervisor.pause()         # silence: nothing else reaches the service
            hold = out.get(timeout=30)
            assert hold.wrench.linear.y == n, hold
            assert hold.wrench.linear.x > DEADLINE_S, hold  # past the deadline, not before
            print({"hold": n, "age_at_hold_s": round(hold.wrench.linear.x, 4)})  # pytest -s
            time.sleep(3 * DEADLINE_S)
            assert out.empty(), "the gate fired again within one silence"
            h = bus.wait_for("health/gate", runtime_pb2.Health,
                             lambda h: any(f.name == "safety_stale" and f.active
                                           for f in h.faults), timeout=10)
            assert "safety/state stale" in next(f.detail for f in h.faults
                                                if f.name == "safety_stale")
            supervisor.resume()
            bus.wait_for("health/gate", runtime_pb2.Health,
                         lambda h: any(f.name == "safety_stale" and not f.active
                                       for f in h.faults), timeout=30)
    finally:
        supervisor.close()
        proc.stop()
    assert "HOLD: safety/state stale" in proc.output()
