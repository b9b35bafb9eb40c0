"""The PX4-like and ArduPilot-like autopilot emulators in their own processes, driven over real
loopback UDP with pymavlink: the documented rules a companion computer meets."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from tdacm.devices import mavlink_frames as mf

TIMEOUT_S = 15.0  # generous: only a failing run waits it out
VEL_TOL = 0.05  # m/s, after 1 s of a 0.15 s first-order response
POSCTL = mf.px4_custom_mode(mf.Px4MainMode.POSCTL)
OFFBOARD = mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)


class Emulator:
    def __init__(self, *sets: str) -> None:
        argv = [sys.executable, "-m", "services.cli.main", "run", "vehicle.emulator",
                "--log-level", "WARNING", *[a for s in sets for a in ("--set", s)]]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"emulator did not start: rc={self.proc.wait(5)}")
        self.info = json.loads(line)

    def close(self) -> None:
        self.proc.terminate()
        assert self.proc.wait(10) == 0


@pytest.fixture
def emulator() -> Iterator[Callable[..., Emulator]]:
    started: list[Emulator] = []

    def start(*sets: str) -> Emulator:
        e = Emulator(*sets)
        started.append(e)
        return e

    yield start
    for e in started:
        e.close()


class Link:
    """A companion computer (component 191) on its own UDP socket."""

    def __init__(self, e: Emulator) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{e.info['port']}",
                                            source_system=1, source_component=191)
        self.m.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                  0, 0, 0)

    def recv(self, type_: str | list[str], pred: Callable[[Any], bool] = lambda m: True,
             timeout: float = TIMEOUT_S, feed: Callable[[], None] | None = None) -> Any:
        deadline = time.monotonic() + timeout
        next_feed = 0.0
        while time.monotonic() < deadline:
            if feed is not None and time.monotonic() >= next_feed:
                feed()
                next_feed = time.monotonic() + 0.05  # 20 Hz
            m = self.m.recv_match(type=type_, blocking=True, timeout=0.02)
            if m is not None and pred(m):
                return m
        raise TimeoutError(f"no {type_} matching within {timeout} s")

    def command(self, cmd: int, *params: float, feed: Callable[[], None] | None = None) -> int:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.recv("COMMAND_ACK", lambda a: a.command == cmd, feed=feed)
        assert (ack.target_system, ack.target_component) == (1, 191)
        return int(ack.result)

    def velocity(self, vx: float, vy: float, vz: float, yaw_rate: float,
                 frame: int = mf.MAV_FRAME_LOCAL_NED) -> Callable[[], None]:
        def send() -> None:
            self.m.mav.set_position_target_local_ned_send(
                0, 1, 1, frame, mf.TYPEMASK_VELOCITY_YAW_RATE, 0, 0, 0, vx, vy, vz, 0, 0, 0,
                0, yaw_rate)
        return send


def test_px4_offboard_rules(emulator: Callable[..., Emulator]) -> None:
    link = Link(emulator("flavor=px4"))
    hb = link.recv("HEARTBEAT")
    assert hb.get_srcComponent() == 1 and hb.autopilot == mav.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == POSCTL and not hb.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED
    assert link.command(mav.MAV_CMD_REQUEST_MESSAGE,
                        mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
    ver = link.recv("AUTOPILOT_VERSION")
    assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert link.command(mav.MAV_CMD_REQUEST_MESSAGE,
                        mav.MAVLINK_MSG_ID_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    assert link.recv("HOME_POSITION").latitude != 0
    for t in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYS_STATUS"):
        link.recv(t)  # streamed by default on PX4
    assert link.recv("SYS_STATUS").voltage_battery > 0
    set_offboard = (mav.MAV_CMD_DO_SET_MODE, mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    mf.Px4MainMode.OFFBOARD, 0)
    # denied before any setpoint stream
    assert link.command(*set_offboard) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    feed = link.velocity(1.0, -0.5, 0.0, 0.2)
    # a stream for only 0.5 s (> 2 Hz) is still too short
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        feed()
        time.sleep(0.05)
    assert link.command(*set_offboard) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    t_end = time.monotonic() + 0.8  # now > 1 s in total, at 20 Hz
    while time.monotonic() < t_end:
        feed()
        time.sleep(0.05)
    assert link.command(*set_offboard, feed=feed) == mav.MAV_RESULT_ACCEPTED
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, feed=feed) == \
        mav.MAV_RESULT_ACCEPTED
    hb = link.recv("HEARTBEAT", lambda m: m.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED, feed=feed)
    assert hb.custom_mode == OFFBOARD
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        lp = link.recv("LOCAL_POSITION_NED", feed=feed)
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx((1.0, -0.5, 0.0), abs=VEL_TOL)
    att = link.recv("ATTITUDE", feed=feed)
    assert att.yawspeed == pytest.approx(0.2, abs=VEL_TOL)
    # stop the stream: after COM_OF_LOSS_T (1 s) PX4 falls back to Position mode
    t_stop = time.monotonic()
    text = link.recv("STATUSTEXT", lambda m: "Offboard" in m.text, timeout=3.0)
    assert time.monotonic() - t_stop > 0.9
    assert "Position" in text.text
    link.recv("HEARTBEAT", lambda m: m.custom_mode == POSCTL)
    link.recv("LOCAL_POSITION_NED", lambda m: abs(m.vx) < VEL_TOL)  # holds position


def test_ardupilot_guided_and_requested_telemetry(emulator: Callable[..., Emulator]) -> None:
    link = Link(emulator("flavor=ardupilot"))
    hb = link.recv("HEARTBEAT")
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    # nothing but heartbeats until a stream is requested
    t_end = time.monotonic() + 1.2
    while time.monotonic() < t_end:
        m = link.m.recv_match(blocking=True, timeout=0.05)
        assert m is None or m.get_type() in ("HEARTBEAT",)
    assert link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                        50_000) == mav.MAV_RESULT_ACCEPTED
    link.recv("LOCAL_POSITION_NED")
    assert link.command(mav.MAV_CMD_DO_SET_MODE, mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        mf.ArduCopterMode.GUIDED) == mav.MAV_RESULT_ACCEPTED
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    hb = link.recv("HEARTBEAT", lambda m: m.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.custom_mode == mf.ArduCopterMode.GUIDED
    feed = link.velocity(0.0, 0.8, 0.0, 0.0, frame=mf.MAV_FRAME_BODY_NED)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        lp = link.recv("LOCAL_POSITION_NED", feed=feed)
    assert (lp.vx, lp.vy) == pytest.approx((0.0, 0.8), abs=VEL_TOL)  # yaw 0: body = NED
    # one last target, then silence: it times out after 3 s, the copter stops, still GUIDED
    t_stop = time.monotonic()
    lp = link.recv("LOCAL_POSITION_NED", lambda m: abs(m.vy) < VEL_TOL, timeout=6.0)
    assert time.monotonic() - t_stop > 2.9
    assert link.recv("HEARTBEAT").custom_mode == mf.ArduCopterMode.GUIDED
