"""The runtime across real processes on a real router: round trip, rejection, liveliness,
shutdown and configuration errors."""

from __future__ import annotations

import math
import signal
import sys
import time

import pytest

from schemas import force_pb2, runtime_pb2
from tests.support.bus import Bus
from tests.support.procs import REPO, Proc

RELAY = str(REPO / "tests" / "runtime" / "relay_service.py")
SHUTDOWN_LIMIT_S = 2.0
LIVELINESS_LIMIT_S = 1.0


def start_relay(endpoint: str, *sets: str) -> Proc:
    args = [sys.executable, RELAY, "--set", f"zenoh.connect=['{endpoint}']",
            "--set", "health_period_s=0.2"]
    for s in sets:
        args += ["--set", s]
    return Proc(args)


def wait_alive(bus: Bus, name: str, present: bool, timeout_s: float) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if (name in bus.alive()) == present:
            return time.monotonic() - t0
        time.sleep(0.02)
    raise TimeoutError(f"{name} alive={not present} after {timeout_s} s")


def wrench(fz: float, fx: float = 0.0) -> force_pb2.WrenchStamped:
    m = force_pb2.WrenchStamped()
    m.header.stamp_ns = 123
    m.header.frame_id = "ft"
    m.wrench.linear.z = fz
    m.wrench.linear.x = fx
    return m


def relay_until(bus: Bus, out, fz: float, timeout_s: float = 10.0) -> force_pb2.WrenchStamped:
    """Publish until the relay answers: tests must not rely on the first message (FACTS)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        bus.publish("test/in", wrench(fz))
        try:
            return out.get(timeout=0.1)
        except Exception:
            continue
    raise TimeoutError("relay never answered")


def test_typed_round_trip_and_counting(zenoh_router: str, bus: Bus) -> None:
    relay = start_relay(zenoh_router, "gain=2.0")
    try:
        out = bus.subscribe("test/out", force_pb2.WrenchStamped)
        got = relay_until(bus, out, 1.5)
        assert got.wrench.linear.z == pytest.approx(3.0)
        assert got.header.stamp_ns == 123 and got.header.frame_id == "ft"
        assert got.header.seq >= 1
        # wrong type, malformed bytes, NaN and a failing handler: rejected, counted, survived
        bus.put_raw("test/in", b"\x00" * 4, "application/protobuf;tdacm.v1.Clock")
        bus.put_raw("test/in", b"\xff\xff\xff", "application/protobuf;tdacm.v1.WrenchStamped")
        bus.publish("test/in", wrench(math.nan))
        bus.publish("test/in", wrench(1.0, fx=-1.0))
        h = bus.wait_for("health/relay", runtime_pb2.Health, lambda h: any(
            t.topic == "test/in" and t.wrong_type >= 1 and t.decode_errors >= 1 and t.invalid >= 1
            for t in h.topics) and h.counters["handler_errors"] >= 1, timeout=10)
        assert any(f.name == "handler_error" and f.active for f in h.faults)
        assert h.state == "degraded"
        # still relaying after all that
        got = relay_until(bus, out, 2.0)
        assert got.wrench.linear.z == pytest.approx(4.0)
    finally:
        assert relay.stop() == 0, relay.output()


def test_liveliness_token_drops_within_a_second_of_sigkill(zenoh_router: str, bus: Bus) -> None:
    relay = start_relay(zenoh_router)
    wait_alive(bus, "relay", True, 10.0)
    relay.popen.send_signal(signal.SIGKILL)
    relay.wait(5)
    assert wait_alive(bus, "relay", False, 5.0) < LIVELINESS_LIMIT_S


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_clean_shutdown_on_signal(zenoh_router: str, bus: Bus, sig: int) -> None:
    relay = start_relay(zenoh_router)
    wait_alive(bus, "relay", True, 10.0)
    t0 = time.monotonic()
    relay.signal(sig)
    rc = relay.wait(10)
    elapsed = time.monotonic() - t0
    assert rc == 0, relay.output()
    assert elapsed < SHUTDOWN_LIMIT_S, f"took {elapsed:.2f} s to stop"
    assert "stopped" in relay.output()


def test_config_errors_exit_2_with_a_clear_message(zenoh_router: str) -> None:
    p = start_relay(zenoh_router, "no_such_key=1")
    assert p.wait(20) == 2
    assert "unknown key 'no_such_key'" in p.output()
    p = start_relay(zenoh_router, "gain=[1,2]")
    assert p.wait(20) == 2
    assert "gain" in p.output()


def test_setup_failure_exits_1(zenoh_router: str) -> None:
    p = start_relay(zenoh_router, "fail_in_setup=true")
    assert p.wait(20) == 1
    assert "asked to fail in setup" in p.output()


def test_sequence_gaps_count_bus_losses_not_ring_drops(zenoh_router: str, bus: Bus) -> None:
    relay = start_relay(zenoh_router)
    try:
        out = bus.subscribe("test/out", force_pb2.WrenchStamped)
        relay_until(bus, out, 1.0)  # the link is up (first-message race)
        pub = bus.publisher("test/in", force_pb2.WrenchStamped)
        payload = wrench(1.0).SerializeToString()
        base = pub.put_bytes(payload) + 1
        for k in (0, 1, 4, 5):  # base+2 and base+3 never sent: 2 lost on the "bus"
            pub.put_bytes(payload, seq_hint=base + k)
            time.sleep(0.02)
        h = bus.wait_for("health/relay", runtime_pb2.Health, lambda h: any(
            t.topic == "test/in" and t.seq_gaps >= 2 for t in h.topics), timeout=10)
        stats = next(t for t in h.topics if t.topic == "test/in")
        assert stats.seq_gaps == 2 and stats.drops == 0
    finally:
        assert relay.stop() == 0, relay.output()


@pytest.mark.parametrize("queue, superseded, drops", [(1, 4, 0), (2, 0, 3)])
def test_newest_only_inputs_count_superseded_not_drops(bus: Bus, queue: int, superseded: int,
                                                       drops: int) -> None:
    """A queue-1 input keeps the newest by design (superseded); a longer ring that overflows
    loses samples it was meant to keep (drops, which health and the soak treat as loss)."""
    import threading

    from services.runtime.bus import Subscription

    sub = Subscription(bus.session, "acm1", f"test/q{queue}", force_pb2.WrenchStamped, None,
                       queue=queue, wakeup=threading.Event(), stale_after_s=None, validate=None,
                       check_finite=True)
    try:
        time.sleep(0.3)  # the subscriber is declared on the router
        for k in range(5):  # never drained: the ring overflows
            bus.publish(f"test/q{queue}", wrench(float(k)))
        deadline = time.monotonic() + 5.0
        while sub.stats.superseded + sub.stats.drops < 4 - (queue - 1) and \
                time.monotonic() < deadline:
            time.sleep(0.02)
        assert (sub.stats.superseded, sub.stats.drops) == (superseded, drops)
    finally:
        sub.undeclare()


def test_a_blocked_session_close_is_abandoned(zenoh_router: str) -> None:
    """Zenoh's session close now and then blocks for seconds (eclipse-zenoh/zenoh#2675); a
    service that has stopped gives up on it after SESSION_CLOSE_TIMEOUT_S instead of waiting
    for the launcher's SIGKILL, and says so. Here the real session's close is held until the
    test releases it; a normal close is not flagged."""
    import threading

    from services.runtime import service as rs
    from services.runtime.settings import ServiceSettings, load_settings
    from tests.runtime.ticker import TickerService

    settings = load_settings(ServiceSettings, None, [f"zenoh.connect=['{zenoh_router}']"])
    release = threading.Event()

    class Held:  # the real session, its close() held until released
        def __init__(self, session: object) -> None:
            self._s = session

        def close(self) -> None:
            release.wait()
            self._s.close()  # type: ignore[attr-defined]

    svc = TickerService(settings)
    svc.start()
    svc.session = Held(svc.session)  # type: ignore[assignment]
    try:
        svc.close()
        assert svc.session_close_hung and svc.session is None
    finally:
        release.set()
    normal = TickerService(settings)
    normal.start()
    normal.close()
    assert not normal.session_close_hung
    from services.cli.up import GRACE_S

    assert rs.SESSION_CLOSE_TIMEOUT_S < GRACE_S  # given up on before the launcher kills it
