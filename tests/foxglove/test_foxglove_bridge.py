"""The Foxglove bridge over the wire: a real router, ``tdacm run foxglove`` as its own process,
and a client that speaks the Foxglove WebSocket protocol itself (tests/support/foxglove_ws.py,
the ``websockets`` package, not the SDK), decoding each payload with the advertised schema
through a fresh protobuf descriptor pool.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

from schemas import controller_pb2, force_pb2, runtime_pb2, safety_pb2, vehicle_pb2, vision_pb2
from schemas.registry import TOPIC_TYPES
from services.foxglove import overlay
from tests.support.bus import Bus
from tests.support.foxglove_ws import SUBPROTOCOLS, Data, FoxgloveClient
from tests.support.procs import Proc, free_port, start_router, start_service, wait_port

RATE_HZ = 2.0  # the bridge's client_rate_hz here: a second release within 0.5 s is refused
PX_TOL = 1e-6  # px: the annotation's endpoints against the line equation (double precision)
K = np.array([[500.0, 0.0, 320.0], [0.0, 480.0, 240.0], [0.0, 0.0, 1.0]])
W, H = 640, 480
S_D = [0.0, 0.05, 1.2, -0.1, -1.0, 0.02]  # (theta, rho) of three desired lines


@dataclass
class Bridge:
    bus: Bus
    url: str
    proc: Proc
    endpoint: str  # the router's

    def client(self) -> FoxgloveClient:
        return FoxgloveClient(self.url)


@pytest.fixture(scope="module")
def bridge() -> Iterator[Bridge]:
    router, endpoint = start_router()
    port = free_port()
    proc = start_service("foxglove", endpoint, f"port={port}", f"client_rate_hz={RATE_HZ}")
    bus = None
    try:
        wait_port(port, 60)
        bus = Bus(endpoint)
        yield Bridge(bus, f"ws://127.0.0.1:{port}", proc, endpoint)
    finally:
        if bus is not None:
            bus.close()
        rc = proc.stop()
        router.stop()
    assert rc == 0, proc.output()[-3000:]


def _until(client: FoxgloveClient, cond, timeout_s: float = 10.0) -> list[Data]:
    """Pump frames until ``cond(data_so_far)``; returns the data frames read."""
    got: list[Data] = []
    deadline = time.monotonic() + timeout_s
    while not cond(got):
        assert time.monotonic() < deadline, "condition not met in time"
        d = client.poll(0.1)
        if d is not None:
            got.append(d)
    return got


def _publishing(bus: Bus, msgs: list[tuple[str, object]], hz: float = 20.0):
    """A thread that publishes ``msgs`` in turn at ``hz`` until the returned event is set."""
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set():
            for topic, msg in msgs:
                bus.publish(topic, msg)  # type: ignore[arg-type]
            time.sleep(1.0 / hz)

    threading.Thread(target=run, daemon=True).start()
    return stop


def test_every_topic_advertised_with_its_protobuf_schema(bridge: Bridge) -> None:
    c = bridge.client()
    try:
        assert c.subprotocol in SUBPROTOCOLS
        info = c.server_info
        assert "clientPublish" in info["capabilities"]
        assert {"json", "protobuf"} <= set(info["supportedEncodings"])
        _until(c, lambda _: set(TOPIC_TYPES) | {overlay.TOPIC} <= set(c.by_topic()))
        for topic, cls in TOPIC_TYPES.items():
            ch = c.by_topic()[topic]
            assert ch.encoding == "protobuf" and ch.schema_name == cls.DESCRIPTOR.full_name
            fields = [f.name for f in ch.message_class().DESCRIPTOR.fields]
            assert fields == [f.name for f in cls.DESCRIPTOR.fields], topic
    finally:
        c.close()


def test_forwards_bus_samples_decoded_with_the_advertised_schema(bridge: Bridge) -> None:
    w = force_pb2.WrenchStamped()
    w.wrench.linear.z, w.wrench.angular.x = 2.5, -0.125
    h = runtime_pb2.Health(service="probe", state="running", counters={"x": 7})
    t0 = time.time_ns()
    stop = _publishing(bridge.bus, [("force/wrench", w), ("health/probe", h)])
    c = bridge.client()
    try:
        # health/probe is no registry topic: its channel appears when its first sample does
        _until(c, lambda _: "health/probe" in c.by_topic())
        assert c.by_topic()["health/probe"].schema_name == "tdacm.v1.Health"
        c.subscribe("force/wrench", "health/probe")
        got = _until(c, lambda g: {d.channel.topic for d in g} >= {"force/wrench", "health/probe"})
    finally:
        stop.set()
        c.close()
    wrench = next(d for d in got if d.channel.topic == "force/wrench")
    m = wrench.decode()
    assert (m.wrench.linear.z, m.wrench.angular.x) == (2.5, -0.125)  # type: ignore[attr-defined]
    assert m.header.seq >= 1  # type: ignore[attr-defined]
    assert t0 <= wrench.log_time_ns <= time.time_ns()  # the bridge's receive time
    probe = next(d for d in got if d.channel.topic == "health/probe").decode()
    assert dict(probe.counters) == {"x": 7}  # type: ignore[attr-defined]


def test_bus_samples_without_a_usable_schema_are_dropped_and_counted(bridge: Bridge) -> None:
    before = _counters(bridge.bus, {})
    health = runtime_pb2.Health(service="x").SerializeToString()
    for _ in range(3):
        bridge.bus.put_raw("odd/text", b"hello", "text/plain")
        bridge.bus.put_raw("odd/unknown", b"", "application/protobuf;tdacm.v1.NoSuchType")
        bridge.bus.put_raw("force/wrench", health, "application/protobuf;tdacm.v1.Health")
        time.sleep(0.05)
    want = {
        f"dropped.{k}": before.get(f"dropped.{k}", 0) + 3
        for k in ("not_protobuf", "unknown_type", "type_mismatch")
    }
    after = _counters(bridge.bus, want)
    assert all(after[k] == n for k, n in want.items()), (want, after)
    c = bridge.client()
    try:
        c.pump(0.5)
        topics = set(c.by_topic())
    finally:
        c.close()
    assert "force/wrench" in topics and not {"odd/text", "odd/unknown"} & topics


def _normalised(u: float, v: float) -> tuple[float, float]:
    return (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]


def test_annotations_draw_the_detected_and_desired_lines(bridge: Bridge) -> None:
    info = CameraCalibration(width=W, height=H, K=K.ravel().tolist(), frame_id="camera")
    ref = controller_pb2.Reference(s_d=S_D, line_ids=[0, 1, 2], f_dn=0.5)
    lines = vision_pb2.LineFeatures(n_reference=3)
    seg = lines.lines.add(id=0, theta=0.0, rho=0.05).segment
    seg.x1, seg.y1, seg.x2, seg.y2 = 100.0, 264.0, 500.0, 264.0
    stop = _publishing(
        bridge.bus, [("camera/info", info), ("controller/reference", ref), ("vision/lines", lines)]
    )
    c = bridge.client()
    try:
        _until(c, lambda _: overlay.TOPIC in c.by_topic())
        c.subscribe(overlay.TOPIC)
        # the first annotations may precede the reference: wait for one with both layers
        got = _until(c, lambda g: any(len(d.decode().points) == 2 for d in g))  # type: ignore[attr-defined]
    finally:
        stop.set()
        c.close()
    ann = next(d for d in got if len(d.decode().points) == 2).decode()  # type: ignore[attr-defined]
    detected, desired = ann.points  # type: ignore[attr-defined]
    assert [(p.x, p.y) for p in detected.points] == [(100.0, 264.0), (500.0, 264.0)]
    assert len(desired.points) == 6 and [t.text for t in ann.texts] == ["d0", "d1", "d2"]  # type: ignore[attr-defined]
    for k in range(3):
        theta, rho = S_D[2 * k], S_D[2 * k + 1]
        ends = desired.points[2 * k : 2 * k + 2]
        for p in ends:  # on the line x sin(theta) + y cos(theta) = rho, within the image
            x, y = _normalised(p.x, p.y)
            assert abs(x * math.sin(theta) + y * math.cos(theta) - rho) * K[0, 0] < PX_TOL
            assert -PX_TOL <= p.x <= W + PX_TOL and -PX_TOL <= p.y <= H + PX_TOL
        # both endpoints on the border: the segment spans the image
        on_border = [min(p.x, W - p.x, p.y, H - p.y) < PX_TOL for p in ends]
        assert all(on_border), (k, [(p.x, p.y) for p in ends])


def _drain(q: queue.Queue, seconds: float) -> list:
    out = []
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        try:
            out.append(q.get(timeout=left))
        except queue.Empty:
            break
    return out


def test_client_estop_and_reset_arrive_on_the_bus(bridge: Bridge) -> None:
    estops = bridge.bus.subscribe("safety/estop", safety_pb2.EStop)
    ops = bridge.bus.subscribe("operator/cmd", safety_pb2.OperatorCommand)
    time.sleep(0.3)  # the subscriptions reach the router
    c = bridge.client()
    try:
        j = c.advertise("safety/estop", "json", "tdacm.v1.EStop")
        p = c.advertise("/safety/estop", "protobuf", "tdacm.v1.EStop")
        r = c.advertise("operator/cmd", "json", "tdacm.v1.OperatorCommand")
        time.sleep(0.3)
        sent_ns = time.time_ns()
        c.publish(j, json.dumps({"engaged": True, "reason": "panel"}).encode())
        c.publish(p, safety_pb2.EStop(engaged=True, source="proto").SerializeToString())
        c.publish(r, json.dumps({"action": "RESET_SAFETY"}).encode())
        got = [estops.get(timeout=5.0) for _ in range(2)]
        op = ops.get(timeout=5.0)
    finally:
        c.close()
    assert [(m.engaged, m.reason) for m in got] == [(True, "panel"), (True, "")]
    assert got[0].source.startswith("foxglove:") and got[1].source.endswith(":proto")
    assert got[1].header.seq == got[0].header.seq + 1  # one stream: the bridge's publisher
    assert 0 <= got[0].header.stamp_ns - sent_ns < 5e9  # the bridge's wall clock on arrival
    assert op.action == safety_pb2.OperatorCommand.RESET_SAFETY


def test_a_panel_estop_trips_the_real_supervisor(bridge: Bridge) -> None:
    """The supervisor's newer-only rule takes the bridge's stream as it takes the CLI's."""
    sup = start_service("safety", bridge.endpoint)
    c = None
    try:
        bridge.bus.wait_for("safety/state", safety_pb2.SafetyState, timeout=60)
        c = bridge.client()
        ch = c.advertise("safety/estop", "json", "tdacm.v1.EStop")
        time.sleep(0.3)
        c.publish(ch, b'{"engaged": true, "reason": "supervisor test"}')
        state = bridge.bus.wait_for(
            "safety/state",
            safety_pb2.SafetyState,
            lambda m: any(r.startswith("e-stop by foxglove:") for r in m.reasons),
            15,
        )
    finally:
        if c is not None:
            c.close()
        rc = sup.stop()
    assert state.latched and state.level != safety_pb2.SafetyState.OK
    assert any(r.endswith("supervisor test") for r in state.reasons), state.reasons
    assert rc == 0, sup.output()[-3000:]


def test_a_taken_port_is_a_configuration_error(bridge: Bridge) -> None:
    port = int(bridge.url.rsplit(":", 1)[1])  # the module's bridge holds it
    second = start_service("foxglove", bridge.endpoint, f"port={port}", "instance=foxglove2")
    rc = second.wait(60)
    assert rc == 2, second.output()[-3000:]  # EXIT_CONFIG
    assert f"cannot serve on 127.0.0.1:{port}" in second.output()


def _counters(bus: Bus, want: dict[str, int]) -> dict[str, int]:
    """The bridge's health counters once they reach ``want`` (the last seen, if never)."""
    last: list[dict[str, int]] = [{}]

    def reached(m: runtime_pb2.Health) -> bool:
        last[0] = dict(m.counters)
        return all(m.counters.get(k, 0) >= n for k, n in want.items())

    try:
        return dict(bus.wait_for("health/foxglove", runtime_pb2.Health, reached, 15).counters)
    except TimeoutError:
        raise AssertionError(f"counters {last[0]} never reached {want}") from None


def test_anything_else_from_a_client_is_refused_and_counted(bridge: Bridge) -> None:
    vcmd = bridge.bus.subscribe("vehicle/cmd", vehicle_pb2.VehicleCommand)
    estops = bridge.bus.subscribe("safety/estop", safety_pb2.EStop)
    time.sleep(0.3)
    before = _counters(bridge.bus, {})
    c = bridge.client()
    try:
        v = c.advertise("vehicle/cmd", "protobuf", "tdacm.v1.VehicleCommand")
        s = c.advertise("safety/estop", "json", "tdacm.v1.OperatorCommand")
        e = c.advertise("safety/estop", "json", "tdacm.v1.EStop")
        o = c.advertise("operator/cmd", "json", "tdacm.v1.OperatorCommand")
        x = c.advertise("safety/estop", "cbor", "tdacm.v1.EStop")
        time.sleep(0.3)
        c.publish(v, vehicle_pb2.VehicleCommand(hold=False).SerializeToString())
        c.publish(s, b'{"action": "RESET_SAFETY"}')
        c.publish(e, b'{"engaged": tru')  # not JSON
        c.publish(e, b'{"engaged": true, "speed": 3}')  # a key outside the schema
        c.publish(e, json.dumps({"engaged": True, "reason": "r" * 300}).encode())
        c.publish(o, b'{"action": "NONE"}')  # commands nothing
        c.publish(x, b"\x00")
        c.publish(99, b"{}")  # never advertised: the SDK drops it before the bridge sees it
        c.publish(e, b'{"engaged": false}')  # a release: passes
        c.publish(e, b'{"engaged": false}')  # another within 1/RATE_HZ
        _until(c, lambda _: len(c.statuses) >= 1, 10)
        want = {
            f"client_refused.{r}": before.get(f"client_refused.{r}", 0) + n
            for r, n in
            # a channel refused at advertise counts there and at each of its messages
            {"topic": 2, "schema": 2, "malformed": 2, "invalid": 2, "encoding": 2, "rate": 1}.items()
        }
        after = _counters(bridge.bus, want)
    finally:
        c.close()
    assert all(after[k] == n for k, n in want.items()), (want, after)
    assert vcmd.empty()  # nothing but the two topics ever reaches the bus
    assert [m.engaged for m in _drain(estops, 1.0)] == [False]
    assert c.statuses[0]["level"] == 1 and "refused" in c.statuses[0]["message"]
