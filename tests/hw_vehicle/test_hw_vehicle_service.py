"""The vehicle service against the PX4-like / ArduPilot-like emulators, each in its own process,
over real loopback UDP and a real Zenoh router. A second MAVLink client (the "observer") reads
the autopilot side directly, so the frame conversions are checked against NED/FRD, not only
round trip."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from schemas import runtime_pb2, safety_pb2, vehicle_pb2
from services.vehicle.signing import write_key
from tdacm.devices import mavlink_frames as mf
from tests.support.bus import Bus
from tests.support.vehicle_rig import VehicleEmulator

TIMEOUT_S = 30.0  # generous: only a failing run waits it out
VEL_TOL = 0.08  # m/s
POS_TOL = 1e-3  # m
POSCTL = mf.px4_custom_mode(mf.Px4MainMode.POSCTL)
Op = safety_pb2.OperatorCommand
RETREAT_SPEED = 0.3  # m/s: well above the velocity tolerance


@pytest.fixture
def emulator() -> Iterator[Callable[..., VehicleEmulator]]:
    started: list[VehicleEmulator] = []

    def start(*sets: str) -> VehicleEmulator:
        started.append(VehicleEmulator(*sets))
        return started[-1]

    yield start
    for e in started:
        e.close()


class Observer:
    """A ground station on its own socket, reading what the autopilot says."""

    def __init__(self, port: int) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
        self.last_hb = 0.0
        self.heartbeat()

    def heartbeat(self) -> None:  # a GCS says it is there once a second
        if time.monotonic() - self.last_hb > 1.0:
            self.m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_hb = time.monotonic()

    def recv(self, type_: str, pred: Callable[[Any], bool] = lambda m: True,
             timeout: float = TIMEOUT_S) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.m.recv_match(type=type_, blocking=True, timeout=0.05)
            if m is not None and m.get_srcComponent() == 1 and pred(m):
                return m
        raise TimeoutError(f"no {type_} matching within {timeout} s")

    def fresh(self, type_: str, pred: Callable[[Any], bool] = lambda m: True) -> Any:
        self.heartbeat()
        while self.m.recv_match(blocking=False) is not None:
            pass
        return self.recv(type_, pred)


class Streamer:
    def __init__(self, bus: Bus, msg: vehicle_pb2.VehicleCommand) -> None:
        self.bus, self.msg = bus, msg
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.03):
            self.msg.header.stamp_ns = time.time_ns()
            self.bus.publish("vehicle/cmd", self.msg)

    def stop(self) -> None:
        self._stop.set()
        self._t.join()


def _cmd(v: tuple[float, float, float], yaw_rate: float = 0.0,
         frame: int = vehicle_pb2.VehicleCommand.WORLD) -> vehicle_pb2.VehicleCommand:
    m = vehicle_pb2.VehicleCommand(yaw_rate=yaw_rate, frame=frame)
    m.velocity.x, m.velocity.y, m.velocity.z = v
    return m


def _state(bus: Bus, pred: Callable[[vehicle_pb2.VehicleState], bool]) -> vehicle_pb2.VehicleState:
    return bus.wait_for("vehicle/state", vehicle_pb2.VehicleState, pred, timeout=TIMEOUT_S)


def _health(bus: Bus, pred: Callable[[runtime_pb2.Health], bool]) -> runtime_pb2.Health:
    return bus.wait_for("health/vehicle", runtime_pb2.Health, pred, timeout=TIMEOUT_S)


def _counter(h: runtime_pb2.Health, name: str) -> int:
    return int(h.counters.get(name, 0))


def _active(h: runtime_pb2.Health, name: str) -> bool:
    return any(f.name == name and f.active for f in h.faults)


def _params_read(bus: Bus, n: int = 2) -> None:
    """The service arms only once it has read the autopilot's offboard-loss parameters."""
    _health(bus, lambda h: _counter(h, "param_values") >= n)


def _fault(bus: Bus, name: str) -> runtime_pb2.Fault:
    h = bus.wait_for("health/vehicle", runtime_pb2.Health,
                     lambda h: any(f.name == name and f.active for f in h.faults),
                     timeout=TIMEOUT_S)
    return next(f for f in h.faults if f.name == name)


def _operator(bus: Bus, action: int) -> None:
    bus.publish("operator/cmd", Op(action=action, source="test"))


def _yaw_w(s: vehicle_pb2.VehicleState) -> float:
    o = s.pose.orientation
    return math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))


def test_px4_frames_operator_arming_stale_hold_and_failsafe(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        safety_ok: Any) -> None:
    e = emulator("flavor=px4")
    obs = Observer(e.port)
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", "failsafe=position",
                "failsafe_after_s=2.5", "cmd_timeout_s=0.3", f"retreat_speed={RETREAT_SPEED}")
    _state(bus, lambda s: s.link_ok and s.mode == "POSCTL" and not s.armed)
    _params_read(bus)
    streamer = Streamer(bus, _cmd((1.0, 0.5, 0.2), yaw_rate=0.3))
    try:
        _operator(bus, Op.OFFBOARD)
        _state(bus, lambda s: s.offboard and s.mode == "OFFBOARD")
        # it never arms by itself: disarmed after the switch, until the operator says ARM
        hb = obs.fresh("HEARTBEAT")
        assert hb.custom_mode == mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)
        assert not hb.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED
        _operator(bus, Op.ARM)
        _state(bus, lambda s: s.armed)
        st = _state(bus, lambda s: abs(s.velocity_world.x - 1.0) < VEL_TOL / 2)
        time.sleep(0.5)
        st = _state(bus, lambda s: True)
        v = st.velocity_world
        assert (v.x, v.y, v.z) == pytest.approx((1.0, 0.5, 0.2), abs=VEL_TOL)
        assert st.twist.angular.z == pytest.approx(0.3, abs=VEL_TOL)  # about world z, up
        # the autopilot's side, NED/FRD: world ENU (x, y, z) -> (y, x, -z); yaw rate flips sign
        lp = obs.fresh("LOCAL_POSITION_NED")
        assert (lp.vx, lp.vy, lp.vz) == pytest.approx((0.5, 1.0, -0.2), abs=VEL_TOL)
        assert obs.fresh("ATTITUDE").yawspeed == pytest.approx(-0.3, abs=VEL_TOL)
        # the supervisor's RETREAT backs off along its direction (world), whatever vehicle/cmd
        retreat = safety_pb2.SafetyState(level=safety_pb2.SafetyState.RETREAT, latched=True)
        retreat.retreat_direction.y = -1.0
        safety_ok.set_state(retreat)
        st = _state(bus, lambda s: abs(s.velocity_world.y + RETREAT_SPEED) < VEL_TOL / 2
                    and abs(s.velocity_world.x) < VEL_TOL / 2)
        lp = obs.fresh("LOCAL_POSITION_NED")  # NED: world -y is south, -x north
        assert (lp.vx, lp.vy, lp.vz) == pytest.approx((-RETREAT_SPEED, 0.0, 0.0), abs=VEL_TOL)
        safety_ok.set_state(safety_pb2.SafetyState(level=safety_pb2.SafetyState.OK))
        _state(bus, lambda s: abs(s.velocity_world.x - 1.0) < VEL_TOL / 2)
        # body frame (yaw-aligned FLU): forward is along the heading
        streamer.msg.CopyFrom(_cmd((0.5, 0.0, 0.0), frame=vehicle_pb2.VehicleCommand.BODY))
        time.sleep(1.0)
        st = _state(bus, lambda s: True)
        yaw = _yaw_w(st)
        assert abs(yaw) > 0.2  # it has turned: the body frame differs from world
        v = st.velocity_world
        assert (v.x, v.y) == pytest.approx((0.5 * math.cos(yaw), 0.5 * math.sin(yaw)),
                                           abs=VEL_TOL)
    finally:
        streamer.stop()
    # stale command: zero-velocity hold at once, still OFFBOARD; then the failsafe (Position)
    t_stop = time.monotonic()
    lp = obs.recv("LOCAL_POSITION_NED", lambda m: math.hypot(m.vx, m.vy) < VEL_TOL / 2)
    assert obs.fresh("HEARTBEAT").custom_mode == mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)
    assert "zero-velocity hold" in _fault(bus, "stale_command").detail
    obs.recv("HEARTBEAT", lambda m: m.custom_mode == POSCTL)
    assert time.monotonic() - t_stop > 2.5  # cmd_timeout_s + failsafe_after_s
    _fault(bus, "failsafe")
    st = _state(bus, lambda s: s.mode == "POSCTL")
    assert not st.offboard and st.armed
    # DISARM in the air: sent unforced, PX4 refuses it; the service says why, still armed
    assert obs.fresh("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_IN_AIR
    _operator(bus, Op.DISARM)
    assert "not landed" in _fault(bus, "command_rejected").detail
    assert obs.fresh("HEARTBEAT").base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED


def test_px4_offboard_denied_before_the_stream_and_loss_fallback(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus) -> None:
    e = emulator("flavor=px4")
    obs = Observer(e.port)
    obs.recv("HEARTBEAT")
    obs.m.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.Px4MainMode.OFFBOARD,
                                0, 0, 0, 0, 0)
    ack = obs.recv("COMMAND_ACK")
    assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # nobody streams setpoints yet
    svc = run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", "failsafe_after_s=30",
                      "link_timeout_s=1.5")
    _state(bus, lambda s: s.link_ok)
    _params_read(bus)
    streamer = Streamer(bus, _cmd((0.3, 0.0, 0.0)))
    try:
        _operator(bus, Op.OFFBOARD)  # the service streams first, then switches
        _state(bus, lambda s: s.offboard)
        _operator(bus, Op.ARM)
        _state(bus, lambda s: s.armed and s.offboard)
        # the companion freezes: no setpoints for > COM_OF_LOSS_T, PX4 falls back to Position
        svc.signal(signal.SIGSTOP)
        try:
            text = obs.recv("STATUSTEXT", lambda m: "Offboard" in m.text)
            assert "Position" in text.text
            obs.recv("HEARTBEAT", lambda m: m.custom_mode == POSCTL)
        finally:
            svc.signal(signal.SIGCONT)
        st = _state(bus, lambda s: s.mode == "POSCTL")
        assert not st.offboard
        assert "POSCTL" in _fault(bus, "offboard_lost").detail
        # the autopilot goes away: its heartbeat stops, the link is reported lost
        e.close()
        assert not _state(bus, lambda s: not s.link_ok).link_ok
        _fault(bus, "link_lost")
    finally:
        streamer.stop()


def test_ardupilot_guided_with_requested_telemetry_and_mocap(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        safety_ok: Any) -> None:
    # GUID_TIMEOUT in the allowed range (the 3 s default is not: the service refuses to arm)
    e = emulator("flavor=ardupilot", "guided_velocity_timeout_s=0.5")
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", "flavor=ardupilot",
                "mocap_object=acm1")
    _state(bus, lambda s: s.link_ok and s.mode == "STABILIZE")
    # mocap -> VISION_POSITION_ESTIMATE: the autopilot's fused position comes back as ours
    tf = FrameTransforms()
    t = tf.transforms.add(parent_frame_id="world", child_frame_id="acm1")
    t.translation.x, t.translation.y, t.translation.z = 1.0, 2.0, 0.5
    t.rotation.z, t.rotation.w = math.sin(0.2), math.cos(0.2)  # yaw 0.4 rad about world z
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        bus.publish("mocap/pose", tf)
        st = bus.wait_for("vehicle/state", vehicle_pb2.VehicleState, timeout=TIMEOUT_S)
        if abs(st.pose.position.x - 1.0) < POS_TOL:
            break
    p = st.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 2.0, 0.5), abs=POS_TOL)
    _params_read(bus, 1)
    streamer = Streamer(bus, _cmd((0.0, -0.6, 0.0)))
    try:
        _operator(bus, Op.OFFBOARD)
        _state(bus, lambda s: s.offboard and s.mode == "GUIDED")
        _operator(bus, Op.ARM)
        _state(bus, lambda s: s.armed)
        # telemetry only flows because the service asked for it (SET_MESSAGE_INTERVAL)
        st = _state(bus, lambda s: abs(s.velocity_world.y + 0.6) < VEL_TOL)
        assert st.pose.position.y < 2.0  # moving toward -y from the mocap fix
    finally:
        streamer.stop()


@pytest.fixture
def keys(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    write_key(a)
    write_key(b)
    return a, b


def test_signed_link_end_to_end_with_parameters_in_range(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        keys: tuple[Path, Path], safety_ok: Any) -> None:
    """Service and autopilot share a key: every command is signed and obeyed; an unsigned
    client's commands are dropped by the autopilot. COM_OF_LOSS_T / COM_OBL_RC_ACT in range."""
    e = emulator("flavor=px4", f"signing_key_file={keys[0]}", "offboard_loss_timeout_s=0.5",
                 "offboard_loss_action=5")
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", f"signing_key_file={keys[0]}")
    _state(bus, lambda s: s.link_ok and s.mode == "POSCTL")
    h = _health(bus, lambda h: _counter(h, "param_values") >= 2)
    assert not _active(h, "autopilot_params") and not _active(h, "mavlink_signature")
    streamer = Streamer(bus, _cmd((0.4, 0.0, 0.0)))
    try:
        _operator(bus, Op.OFFBOARD)
        _state(bus, lambda s: s.offboard)
        _operator(bus, Op.ARM)
        _state(bus, lambda s: s.armed and abs(s.velocity_world.x - 0.4) < VEL_TOL)
        # a ground station without the key tries to switch the vehicle out of OFFBOARD
        obs = Observer(e.port)
        obs.m.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                    mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                    mf.Px4MainMode.POSCTL, 0, 0, 0, 0, 0)
        time.sleep(1.0)
        st = _state(bus, lambda s: True)
        assert st.offboard and st.armed
    finally:
        streamer.stop()
    h = _health(bus, lambda h: True)
    assert _counter(h, "mavlink_unsigned_refused") == 0
    assert _counter(h, "mavlink_bad_signature") == 0
    c = e.close()
    assert c["commands_refused"] >= 1  # the observer's DO_SET_MODE
    assert c["bad_signature"] == 0 and c["param_reads"] >= 2


def test_wrong_key_is_refused_both_ways(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        keys: tuple[Path, Path]) -> None:
    e = emulator("flavor=px4", f"signing_key_file={keys[0]}")
    obs = Observer(e.port)
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", f"signing_key_file={keys[1]}")
    f = _fault(bus, "mavlink_signature")  # the autopilot's heartbeats are dropped
    assert "another key" in f.detail
    _operator(bus, Op.ARM)
    time.sleep(1.0)
    assert not obs.fresh("HEARTBEAT").base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED
    st = _state(bus, lambda s: True)
    assert not st.link_ok and not st.armed
    assert _counter(_health(bus, lambda h: True), "mavlink_bad_signature") > 0
    c = e.close()
    assert c["bad_signature"] > 0 and c["commands_refused"] > 0  # setpoints at least


@pytest.mark.parametrize(("flavor", "sets", "service_flavor", "expect"), [
    ("px4", ["offboard_loss_timeout_s=5", "offboard_loss_action=3"], "px4",
     ["COM_OF_LOSS_T=5 s outside [0.1, 1] s", "COM_OBL_RC_ACT=3 (Return) not in"]),
    ("ardupilot", [], "ardupilot", ["GUID_TIMEOUT=3 s outside [0.1, 1] s"]),  # its 3 s default
    # a PX4-configured service on an ArduPilot: COM_OF_LOSS_T never answered, fail closed
    ("ardupilot", [], "px4", ["no PARAM_VALUE for COM_OF_LOSS_T, COM_OBL_RC_ACT"]),
])
def test_offboard_loss_parameters_out_of_range_refuse_arm(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        flavor: str, sets: list[str], service_flavor: str, expect: list[str],
        safety_ok: Any) -> None:
    e = emulator(f"flavor={flavor}", *sets)
    obs = Observer(e.port)
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", f"flavor={service_flavor}")
    f = _fault(bus, "autopilot_params")
    for text in expect:
        assert text in f.detail
    streamer = Streamer(bus, _cmd((0.4, 0.0, 0.0)))
    try:
        _operator(bus, Op.OFFBOARD)
        _operator(bus, Op.ARM)
        h = _health(bus, lambda h: _counter(h, "arm_refused") >= 2)
        assert expect[0] in next(x.detail for x in h.faults if x.name == "autopilot_params")
        time.sleep(1.0)
        hb = obs.fresh("HEARTBEAT")
        assert not hb.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode not in (mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD),
                                      mf.ArduCopterMode.GUIDED)
    finally:
        streamer.stop()


def test_px4_holds_without_a_fresh_safety_state(
        emulator: Callable[..., VehicleEmulator], run_service: Callable[..., Any], bus: Bus,
        zenoh_router: str) -> None:
    """Fail closed: with no supervisor the vehicle holds whatever vehicle/cmd says; it moves
    while a fresh safety/state OK comes, and holds again once it stops (safety_stale)."""
    from tests.conftest import SafetyOk as Supervisor

    e = emulator("flavor=px4")
    obs = Observer(e.port)
    run_service("vehicle", f"url=udpout:127.0.0.1:{e.port}", "failsafe_after_s=30")
    _state(bus, lambda s: s.link_ok and s.mode == "POSCTL")
    _params_read(bus)
    streamer = Streamer(bus, _cmd((0.8, 0.0, 0.0)))
    supervisor: Supervisor | None = None
    try:
        _operator(bus, Op.OFFBOARD)
        _state(bus, lambda s: s.offboard)
        _operator(bus, Op.ARM)
        _state(bus, lambda s: s.armed and s.offboard)
        assert "no safety/state" in _fault(bus, "safety_stale").detail
        time.sleep(1.0)  # armed, offboard, streamed 0.8 m/s: and yet it holds
        lp = obs.fresh("LOCAL_POSITION_NED")
        assert math.hypot(lp.vx, lp.vy) < VEL_TOL / 2, lp
        supervisor = Supervisor(zenoh_router)
        _state(bus, lambda s: abs(s.velocity_world.x - 0.8) < VEL_TOL / 2)
        supervisor.pause()  # the supervisor dies: hold within its deadline
        obs.recv("LOCAL_POSITION_NED", lambda m: math.hypot(m.vx, m.vy) < VEL_TOL / 2)
        f = _fault(bus, "safety_stale")
        assert "stale" in f.detail and f.count >= 2, f
    finally:
        streamer.stop()
        if supervisor is not None:
            supervisor.close()
