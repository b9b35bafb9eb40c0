"""The sim service as a real process on a real loopback Zenoh router.

Rates are checked loosely (this machine is shared); the image is decoded and the triangle is
found where an independent projection (cv2.projectPoints with the K of camera/info and the
camera pose of sim/truth) puts it; commands move the vehicle and the tendons; an impossible
real-time factor is reported as an overrun; bad settings exit with status 2.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import arm_pb2, force_pb2, runtime_pb2, safety_pb2, sim_pb2, vehicle_pb2
from tests.conftest import SafetyOk
from tests.support.bus import Bus
from tests.support.procs import Proc, start_router, start_service, tdacm_argv

RATE_FRACTION = 0.5
"""Outputs must reach this fraction of their nominal rate (loose: shared 2-core machine)."""
SIM_RATE_FRACTION = 0.6
"""Outputs per second of sim time must reach this fraction of nominal (and never exceed it)."""
START_TIMEOUT_S = 90.0
"""The first start may JIT-compile the model's kernels."""
TRIANGLE_CENTER = (0.0, 0.97)
"""(x, z) m on the wall y = 0, set explicitly so that the test knows the target."""
SIDE = 0.2


def _drain(q: queue.Queue) -> list:
    out = []
    while True:
        try:
            out.append(q.get_nowait())
        except queue.Empty:
            return out


def _wait_up(bus: Bus, proc: Proc, timeout: float = START_TIMEOUT_S) -> None:
    try:
        bus.wait_for("sim/truth", sim_pb2.SimTruth, timeout=timeout)
    except TimeoutError:
        raise AssertionError(f"sim did not come up:\n{proc.output()[-3000:]}") from None


@pytest.fixture(scope="module")
def sim() -> Iterator[tuple[Proc, Bus]]:
    router, endpoint = start_router()
    proc = start_service(
        "sim", endpoint, "rates.truth=30.303", "scene.noise_sigma=0",
        f"scene.triangle_center=[{TRIANGLE_CENTER[0]}, {TRIANGLE_CENTER[1]}]",
        "vehicle_cmd_timeout_s=0.3", "steps_per_wake=2")  # bursts keep rates and stamps exact
    bus = Bus(endpoint)
    try:
        _wait_up(bus, proc)
        yield proc, bus
    finally:
        bus.close()
        proc.stop()
        router.stop()


def _stamp_ns(m) -> int:
    if isinstance(m, CompressedImage | CameraCalibration):
        return m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
    if isinstance(m, FrameTransforms):
        ts = m.transforms[0].timestamp
        return ts.seconds * 1_000_000_000 + ts.nanos
    return m.header.stamp_ns


def test_outputs_at_their_rates(sim: tuple[Proc, Bus]) -> None:
    _, bus = sim
    nominal = {"force/wrench": (force_pb2.WrenchStamped, 1000), "camera/image":
               (CompressedImage, 30), "camera/info": (CameraCalibration, 30),
               "mocap/pose": (FrameTransforms, 100), "vehicle/state":
               (vehicle_pb2.VehicleState, 100), "arm/state": (arm_pb2.ArmState, 100),
               "sim/truth": (sim_pb2.SimTruth, 30.303), "clock": (sim_pb2.Clock, 1000)}
    qs = {t: bus.subscribe(t, T) for t, (T, _) in nominal.items()}
    time.sleep(0.5)
    for q in qs.values():
        _drain(q)
    t0 = time.monotonic()
    time.sleep(2.0)
    dt = time.monotonic() - t0
    got = {topic: _drain(q) for topic, q in qs.items()}
    clock = [m.header.stamp_ns for m in got["clock"]]
    rtf = (clock[-1] - clock[0]) * 1e-9 / dt
    for topic, (_, hz) in nominal.items():
        stamps = np.array([_stamp_ns(m) for m in got[topic]])
        n = len(stamps)
        # per wall second: loosely (the machine is shared; the sim reports its RTF honestly) ...
        assert n >= RATE_FRACTION * min(rtf, 1.0) * hz * dt, f"{topic}: {n / dt:.1f} Hz of {hz}"
        # ... per second of sim time: the decimation of the 1 kHz physics is exact
        span = (stamps[-1] - stamps[0]) * 1e-9
        hz = 1000.0 / round(1000.0 / hz)
        # (samples may be lost to Zenoh's drop-on-congestion when this machine is overloaded:
        # the test's own subscriber decodes ~2300 messages/s in Python)
        assert SIM_RATE_FRACTION * hz <= (n - 1) / span <= 1.01 * hz, \
            f"{topic}: {(n - 1) / span:.1f} Hz of sim time"
    assert rtf > 0.2, f"the sim ran at {rtf:.2f} x real time"
    # stamps are sim time in ns, strictly increasing by whole 1 ms steps on the 1 kHz stream
    w = np.array([m.header.stamp_ns for m in got["force/wrench"]])
    assert np.all(np.diff(w) > 0) and np.all(np.diff(w) % 1_000_000 == 0)


def test_image_shows_the_triangle_where_the_truth_says(sim: tuple[Proc, Bus]) -> None:
    _, bus = sim
    qi = bus.subscribe("camera/image", CompressedImage)
    qt = bus.subscribe("sim/truth", sim_pb2.SimTruth)
    info = bus.wait_for("camera/info", CameraCalibration)
    K = np.reshape(info.K, (3, 3))
    D = np.asarray(info.D)
    time.sleep(1.5)
    truths = {m.header.stamp_ns: m for m in _drain(qt)}
    pairs = []
    for im in _drain(qi):
        t_ns = im.timestamp.seconds * 1_000_000_000 + im.timestamp.nanos
        if t_ns in truths:
            pairs.append((im, truths[t_ns]))
    assert pairs, "no image with a sim/truth of the same stamp"
    im, tr = pairs[-1]
    img = cv2.imdecode(np.frombuffer(im.data, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (info.height, info.width) == (480, 640)
    # independent projection of the paper's triangle: XZ plane, apex up
    r = SIDE / math.sqrt(3.0)
    ang = np.pi / 2 + np.arange(3) * 2 * np.pi / 3
    V = np.column_stack([TRIANGLE_CENTER[0] + r * np.cos(ang), np.zeros(3),
                         TRIANGLE_CENTER[1] + r * np.sin(ang)])
    q = tr.camera.orientation
    R_w_cam = _quat_to_R(q.x, q.y, q.z, q.w)
    t_w_cam = np.array([tr.camera.position.x, tr.camera.position.y, tr.camera.position.z])
    rvec, _ = cv2.Rodrigues(R_w_cam.T)
    uv, _ = cv2.projectPoints(V, rvec, -R_w_cam.T @ t_w_cam, K, D)
    uv = uv.reshape(-1, 2)
    # the dark region of the image is the projected triangle
    dark = (img < 110).astype(np.uint8)
    mask = np.zeros_like(dark)
    cv2.fillPoly(mask, [np.round(uv * 16).astype(np.int32)], 1, shift=4)
    inside = mask.astype(bool)
    assert inside.sum() > 5000, "the triangle should be well in view"
    agree = float((dark.astype(bool) == inside).mean())
    assert agree > 0.99, f"only {agree:.4f} of the pixels agree with the projection"
    m = cv2.moments(dark, binaryImage=True)
    centroid = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
    assert np.linalg.norm(centroid - uv.mean(axis=0)) < 1.0


def test_commands_move_the_uav_and_the_tendons(sim: tuple[Proc, Bus]) -> None:
    _, bus = sim
    supervisor = SafetyOk(bus.endpoint)  # the sim's actuators move only while it says OK
    try:
        _commands_move_the_uav_and_the_tendons(bus)
    finally:
        supervisor.close()


def _commands_move_the_uav_and_the_tendons(bus: Bus) -> None:
    x0 = bus.wait_for("vehicle/state", vehicle_pb2.VehicleState).pose.position.x
    cmd = vehicle_pb2.VehicleCommand(frame=vehicle_pb2.VehicleCommand.WORLD)
    cmd.velocity.x = 0.3  # along the wall, away from it nothing changes
    pull = np.full(4, 0.00025)
    pull[0] += 0.003
    arm = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.TENDON_DISPLACEMENT, values=pull.tolist())
    qs = bus.subscribe("vehicle/state", vehicle_pb2.VehicleState)
    t_sim0 = bus.wait_for("clock", sim_pb2.Clock).header.stamp_ns
    t_end = time.monotonic() + 15.0
    st = None
    while time.monotonic() < t_end:  # 2 s of sim time, whatever the machine's load
        bus.publish("vehicle/cmd", cmd)
        bus.publish("arm/cmd", arm)
        time.sleep(0.02)
        states = _drain(qs)
        st = states[-1] if states else st
        if st is not None and st.header.stamp_ns - t_sim0 > 2_000_000_000:
            break
    assert st is not None
    assert st.pose.position.x - x0 > 0.2
    assert st.velocity_world.x > 0.1
    a = bus.wait_for("arm/state", arm_pb2.ArmState)
    np.testing.assert_allclose(a.tendon_length, pull, atol=3e-4)
    assert a.tendon_tension[0] > a.tendon_tension[1]
    # with the command gone the vehicle stops (command timeout -> hold), within 2.5 s sim time
    t_last = st.header.stamp_ns
    t_end = time.monotonic() + 20.0
    while time.monotonic() < t_end and st.header.stamp_ns - t_last < 2_500_000_000:
        time.sleep(0.05)
        states = _drain(qs)
        st = states[-1] if states else st
    assert abs(st.velocity_world.x) < 0.05
    h = bus.wait_for("health/sim", runtime_pb2.Health)
    assert h.counters["vehicle_cmd_timeouts"] >= 1


def _drive(bus: Bus, level: int | None, cmd: vehicle_pb2.VehicleCommand, sim_s: float,
           retreat: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> vehicle_pb2.VehicleState:
    """Publish ``cmd`` and a safety/state of ``level`` (None: none) for ``sim_s`` of sim time;
    the last state."""
    qs = bus.subscribe("vehicle/state", vehicle_pb2.VehicleState)
    t0 = bus.wait_for("clock", sim_pb2.Clock).header.stamp_ns
    safety = safety_pb2.SafetyState(level=level or 0, latched=level != safety_pb2.SafetyState.OK)
    safety.retreat_direction.x, safety.retreat_direction.y, safety.retreat_direction.z = retreat
    st = None
    t_end = time.monotonic() + 30.0
    while time.monotonic() < t_end:
        if level is not None:
            bus.publish("safety/state", safety)
        bus.publish("vehicle/cmd", cmd)
        time.sleep(0.02)
        states = _drain(qs)
        st = states[-1] if states else st
        if st is not None and st.header.stamp_ns - t0 > sim_s * 1e9:
            break
    assert st is not None
    return st


def test_the_sim_obeys_the_supervisor_like_the_vehicle_service(sim: tuple[Proc, Bus]) -> None:
    _, bus = sim
    cmd = vehicle_pb2.VehicleCommand(frame=vehicle_pb2.VehicleCommand.WORLD)
    cmd.velocity.x = 0.3
    L = safety_pb2.SafetyState
    try:
        # HOLD: a moving command is ignored, the UAV comes to rest, the tendons hold
        st = _drive(bus, L.HOLD, cmd, 1.5)
        assert abs(st.velocity_world.x) < 0.03, st.velocity_world
        held = np.array(bus.wait_for("arm/state", arm_pb2.ArmState).tendon_length)
        arm = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.TENDON_DISPLACEMENT,
                                 values=(held + np.array([0.004, 0.0, -0.004, 0.0])).tolist())
        for _ in range(25):
            bus.publish("arm/cmd", arm)
            time.sleep(0.02)
        st = _drive(bus, L.HOLD, cmd, 0.5)
        np.testing.assert_allclose(bus.wait_for("arm/state", arm_pb2.ArmState).tendon_length,
                                   held, atol=3e-4)
        # RETREAT: the UAV backs off along the supervisor's direction at retreat_speed
        st = _drive(bus, L.RETREAT, cmd, 1.5, retreat=(0.0, -1.0, 0.0))
        assert st.velocity_world.y == pytest.approx(-0.05, abs=0.02)
        assert abs(st.velocity_world.x) < 0.03
        # OK again: the command moves it
        st = _drive(bus, L.OK, cmd, 1.5)
        assert st.velocity_world.x > 0.1
    finally:
        bus.publish("safety/state", L(level=L.OK))


def test_the_sim_holds_without_a_fresh_safety_state(sim: tuple[Proc, Bus]) -> None:
    """Fail closed: with no supervisor (none yet, or silent for its deadline) a moving command
    does not move the UAV, and health says why; a stand-in supervisor lets it move."""
    _, bus = sim
    cmd = vehicle_pb2.VehicleCommand(frame=vehicle_pb2.VehicleCommand.WORLD)
    cmd.velocity.x = 0.3
    qs = bus.subscribe("vehicle/state", vehicle_pb2.VehicleState)
    t0 = bus.wait_for("clock", sim_pb2.Clock).header.stamp_ns
    st = None
    t_end = time.monotonic() + 30.0
    while time.monotonic() < t_end:  # 1.5 s of sim time of commands, no safety/state
        bus.publish("vehicle/cmd", cmd)
        time.sleep(0.02)
        states = _drain(qs)
        st = states[-1] if states else st
        if st is not None and st.header.stamp_ns - t0 > 1.5e9:
            break
    assert st is not None and abs(st.velocity_world.x) < 0.03, st
    h = bus.wait_for("health/sim", runtime_pb2.Health,
                     lambda m: any(f.name == "safety_stale" and f.active for f in m.faults))
    assert h.counters["safety_stale"] >= 1
    supervisor = SafetyOk(bus.endpoint)
    try:
        st = _drive(bus, None, cmd, 1.5)
        assert st.velocity_world.x > 0.1
    finally:
        supervisor.close()


def test_impossible_real_time_factor_is_reported() -> None:
    router, endpoint = start_router()
    proc = start_service("sim", endpoint, "real_time_factor=200", "rates.camera=0")
    bus = Bus(endpoint)
    try:
        _wait_up(bus, proc)
        h = bus.wait_for("health/sim", runtime_pb2.Health,
                         lambda m: any(f.name == "overrun" and f.active for f in m.faults),
                         timeout=10.0)
        assert h.counters["time_slips"] >= 1
        assert h.state == "degraded"
        f = next(f for f in h.faults if f.name == "overrun")
        assert "real-time factor" in f.detail
    finally:
        bus.close()
        proc.stop()
        router.stop()


def test_lockstep_follows_the_driving_clock() -> None:
    router, endpoint = start_router()
    proc = start_service("sim", endpoint, "pacing=lockstep", "rates.clock=0", "rates.truth=1000")
    bus = Bus(endpoint)
    qt = bus.subscribe("sim/truth", sim_pb2.SimTruth)
    qi = bus.subscribe("camera/image", CompressedImage)
    try:
        t0 = 1_000_000_000
        seen: list[sim_pb2.SimTruth] = []
        deadline = time.monotonic() + START_TIMEOUT_S
        while not seen and time.monotonic() < deadline:  # the first clock sets time zero
            bus.publish("clock", _clock(t0))
            time.sleep(0.2)
            seen = _drain(qt)
        assert seen, f"sim did not start:\n{proc.output()[-3000:]}"
        for k in range(1, 6):
            bus.publish("clock", _clock(t0 + k * 20_000_000))
            time.sleep(0.05)
        # wait for the steps, not a fixed time: a loaded box runs 100 steps of the full
        # dynamics and 4 renders in well over 0.5 s
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            time.sleep(0.2)
            seen += _drain(qt)
            if max(m.header.stamp_ns for m in seen) >= t0 + 100_000_000:
                break
        time.sleep(0.5)  # nothing past the last clock may follow
        seen += _drain(qt)
        last = max(seen, key=lambda m: m.header.stamp_ns)
        assert last.header.stamp_ns == t0 + 100_000_000
        assert last.step == 100
        # lock-step renders every frame before stepping on: steps 0, 33, 66 and 99
        stamps = sorted(m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
                        for m in _drain(qi))
        assert stamps == [t0 + k * 33_000_000 for k in range(4)]
        time.sleep(0.3)  # no clock, no time
        assert not _drain(qt)
    finally:
        bus.close()
        proc.stop()
        router.stop()


@pytest.mark.parametrize("override, message", [
    ("rates.force=5000", "exceeds physics_hz"),
    ("pacing=lockstep", "drive itself"),
    ("no_such_key=1", "unknown key"),
    ("preset=nope", "preset"),
])
def test_bad_settings_exit_with_status_2(override: str, message: str) -> None:
    p = Proc(tdacm_argv("run", "sim", "--set", "zenoh.connect=['tcp/127.0.0.1:9']",
                        "--set", override))
    assert p.wait(60) == 2, p.output()
    assert message in p.output()


def test_example_config_is_valid() -> None:
    p = Proc(tdacm_argv("run", "sim", "--config", "services/sim/example.yaml", "--print-settings", "json"))
    assert p.wait(60) == 0, p.output()
    assert '"pacing": "realtime"' in p.output()


def _clock(t_ns: int) -> sim_pb2.Clock:
    m = sim_pb2.Clock(rate=1.0)
    m.header.stamp_ns = t_ns
    return m


def _quat_to_R(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
