"""The PX4-like and ArduPilot-like autopilot emulators in their own processes, driven over real
loopback UDP with pymavlink: the documented rules a companion computer meets."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from services.vehicle.signing import read_key, write_key
from tdacm.devices import mavlink_frames as mf
from tests.support.vehicle_rig import VehicleEmulator

TIMEOUT_S = 15.0  # generous: only a failing run waits it out
VEL_TOL = 0.05  # m/s, after 1 s of a 0.15 s first-order response
POSCTL = mf.px4_custom_mode(mf.Px4MainMode.POSCTL)
OFFBOARD = mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)
AUTO_LAND = mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LAND)
# MAV_MODE_FLAG bits
CUSTOM, AUTO, GUIDED, STABILIZE, MANUAL_INPUT, ARMED = 1, 4, 8, 16, 64, 128
NO_ACK_S = 2.0  # a refused (dropped) command: no COMMAND_ACK in this long


@pytest.fixture
def emulator() -> Iterator[Callable[..., VehicleEmulator]]:
    started: list[VehicleEmulator] = []

    def start(*sets: str) -> VehicleEmulator:
        e = VehicleEmulator(*sets)
        started.append(e)
        return e

    yield start
    for e in started:
        e.close()
        assert e.returncode == 0  # a clean exit on SIGTERM


class Link:
    """A companion computer (component 191) on its own UDP socket (signed with ``key``)."""

    def __init__(self, e: VehicleEmulator, key: bytes | None = None) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{e.port}",
                                            source_system=1, source_component=191)
        if key is not None:
            self.m.setup_signing(key, sign_outgoing=True)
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

    def fresh_heartbeat(self) -> Any:
        """The next HEARTBEAT (1 Hz) after what is queued: what arrives after a COMMAND_ACK was
        sent after it, on one loopback socket."""
        while self.m.recv_match(blocking=False) is not None:
            pass
        return self.recv("HEARTBEAT")

    def command(self, cmd: int, *params: float, feed: Callable[[], None] | None = None,
                timeout: float = TIMEOUT_S) -> int:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.recv("COMMAND_ACK", lambda a: a.command == cmd, feed=feed, timeout=timeout)
        assert (ack.target_system, ack.target_component) == (1, 191)
        return int(ack.result)

    def velocity(self, vx: float, vy: float, vz: float, yaw_rate: float,
                 frame: int = mf.MAV_FRAME_LOCAL_NED) -> Callable[[], None]:
        def send() -> None:
            self.m.mav.set_position_target_local_ned_send(
                0, 1, 1, frame, mf.TYPEMASK_VELOCITY_YAW_RATE, 0, 0, 0, vx, vy, vz, 0, 0, 0,
                0, yaw_rate)
        return send


def test_px4_offboard_rules(emulator: Callable[..., VehicleEmulator]) -> None:
    link = Link(emulator("flavor=px4"))
    hb = link.recv("HEARTBEAT")
    assert hb.get_srcComponent() == 1 and hb.autopilot == mav.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == POSCTL
    assert hb.base_mode == CUSTOM | MANUAL_INPUT | STABILIZE  # PX4, POSCTL, disarmed: 81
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
    # denied before any setpoint
    assert link.command(*set_offboard) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    feed = link.velocity(1.0, -0.5, 0.0, 0.2)
    # one setpoint, then silence for longer than COM_OF_LOSS_T (1 s): too old, denied
    feed()
    time.sleep(1.3)
    assert link.command(*set_offboard) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    # one fresh setpoint is enough (offboardCheck: younger than COM_OF_LOSS_T), no 1 s stream
    feed()
    assert link.command(*set_offboard, feed=feed) == mav.MAV_RESULT_ACCEPTED
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, feed=feed) == \
        mav.MAV_RESULT_ACCEPTED
    hb = link.recv("HEARTBEAT", lambda m: m.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED, feed=feed)
    assert hb.custom_mode == OFFBOARD
    assert hb.base_mode == CUSTOM | STABILIZE | ARMED  # OFFBOARD velocity control: 145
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


def test_ardupilot_guided_and_requested_telemetry(emulator: Callable[..., VehicleEmulator]) -> None:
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


def test_px4_disarm_in_air_needs_force_and_auto_base_mode(emulator: Callable[..., VehicleEmulator]) -> None:
    """PX4's Commander::disarm: an unforced disarm while not landed is TEMPORARILY_REJECTED;
    param2 = 21196 forces it. On the ground an unforced one is accepted."""
    link = Link(emulator("flavor=px4", "initial_altitude_m=1.0"))  # armed, hovering, POSCTL
    hb = link.recv("HEARTBEAT")
    assert hb.base_mode == CUSTOM | MANUAL_INPUT | STABILIZE | ARMED
    assert link.recv("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_IN_AIR
    disarm = (mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    link.m.mav.command_long_send(1, 1, *disarm[:1], 0, 0, 0, 0, 0, 0, 0, 0)
    assert "not landed" in link.recv("STATUSTEXT", lambda m: "Disarm" in m.text).text
    ack = link.recv("COMMAND_ACK", lambda a: a.command == disarm[0])
    assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert link.fresh_heartbeat().base_mode & ARMED  # still flying
    assert link.command(*disarm, 21195) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # not the magic
    assert link.command(*disarm, 21196) == mav.MAV_RESULT_ACCEPTED
    assert not link.fresh_heartbeat().base_mode & ARMED
    # on the ground: arm, an unforced disarm is accepted
    link2 = Link(emulator("flavor=px4"))
    link2.recv("HEARTBEAT")
    assert link2.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert link2.fresh_heartbeat().base_mode & ARMED
    assert link2.command(*disarm) == mav.MAV_RESULT_ACCEPTED
    assert not link2.fresh_heartbeat().base_mode & ARMED
    # AUTO modes: AUTO + GUIDED + STABILIZE (PX4's HEARTBEAT stream)
    assert link2.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, mf.Px4MainMode.AUTO,
                         mf.Px4AutoSubMode.LOITER) == mav.MAV_RESULT_ACCEPTED
    hb = link2.recv("HEARTBEAT", lambda m: m.custom_mode != POSCTL)
    assert hb.base_mode == CUSTOM | AUTO | GUIDED | STABILIZE


def _param(link: Link, name: str) -> Any:
    link.m.mav.param_request_read_send(1, 1, name.encode(), -1)
    return link.recv("PARAM_VALUE", lambda m: m.param_id == name)


def test_offboard_loss_parameters_are_served_and_obeyed(emulator: Callable[..., VehicleEmulator]) -> None:
    link = Link(emulator("flavor=px4", "offboard_loss_timeout_s=0.5", "offboard_loss_action=4"))
    link.recv("HEARTBEAT")
    p = _param(link, "COM_OF_LOSS_T")
    assert p.param_type == mav.MAV_PARAM_TYPE_REAL32 and p.param_value == pytest.approx(0.5)
    assert (p.param_count, p.param_index) == (2, 0)
    p = _param(link, "COM_OBL_RC_ACT")  # INT32, its bytes in the float field (PX4)
    assert p.param_type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 4
    # COM_OBL_RC_ACT = 4: losing the setpoints in OFFBOARD lands, after COM_OF_LOSS_T = 0.5 s
    feed = link.velocity(0.0, 0.0, -0.5, 0.0)
    assert link.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, feed=feed) == \
        mav.MAV_RESULT_ACCEPTED
    assert link.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, mf.Px4MainMode.OFFBOARD, 0,
                        feed=feed) == mav.MAV_RESULT_ACCEPTED
    link.recv("LOCAL_POSITION_NED", lambda m: m.z < -0.2, feed=feed)  # climbing
    t_stop = time.monotonic()
    text = link.recv("STATUSTEXT", lambda m: "Offboard" in m.text, timeout=3.0)
    assert "Land" in text.text and time.monotonic() - t_stop > 0.4
    link.recv("HEARTBEAT", lambda m: m.custom_mode == AUTO_LAND)
    # ArduPilot: GUID_TIMEOUT as a float
    ap = Link(emulator("flavor=ardupilot", "guided_velocity_timeout_s=0.75"))
    ap.recv("HEARTBEAT")
    p = _param(ap, "GUID_TIMEOUT")
    assert p.param_type == mav.MAV_PARAM_TYPE_REAL32 and p.param_value == pytest.approx(0.75)


@pytest.fixture
def keys(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    write_key(a)
    write_key(b)
    return a, b


def test_signing_refuses_unsigned_and_wrongly_signed_commands(
        emulator: Callable[..., VehicleEmulator], keys: tuple[Path, Path]) -> None:
    key_a, key_b = keys
    assert os.stat(key_a).st_mode & 0o777 == 0o600
    e = emulator("flavor=px4", f"signing_key_file={key_a}")
    arm = (mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    # unsigned: telemetry still arrives (signed; this client does not check), commands do not
    plain = Link(e)
    hb = plain.recv("HEARTBEAT")
    assert hb.get_msgbuf()[2] & mav.MAVLINK_IFLAG_SIGNED and not hb.base_mode & ARMED
    with pytest.raises(TimeoutError):
        plain.command(*arm, timeout=NO_ACK_S)
    # signed with another key: refused the same way
    wrong = Link(e, read_key(key_b))
    with pytest.raises(TimeoutError):
        wrong.command(*arm, timeout=NO_ACK_S)
    assert not plain.fresh_heartbeat().base_mode & ARMED
    # signed with the key: accepted
    good = Link(e, read_key(key_a))
    assert good.command(*arm) == mav.MAV_RESULT_ACCEPTED
    assert good.fresh_heartbeat().base_mode & ARMED
    c = e.close()
    assert c["unsigned_refused"] >= 2  # the plain heartbeat and ARM at least
    assert c["bad_signature"] >= 2  # the wrong heartbeat and ARM at least
    assert c["commands_refused"] >= 2 and c["unsigned_accepted"] == 0


def test_forged_future_timestamp_does_not_lock_out_the_signed_sender(
        emulator: Callable[..., VehicleEmulator], keys: tuple[Path, Path]) -> None:
    """A wrong-key message with the real sender's link id, system, component and a timestamp an
    hour ahead must not make the real sender's messages 'old' (pymavlink records the timestamp
    before checking the signature; services.vehicle.signing.verify_before_timestamp)."""
    e = emulator("flavor=px4", f"signing_key_file={keys[0]}")
    good = Link(e, read_key(keys[0]))
    good.recv("HEARTBEAT")
    forger = mavutil.mavlink_connection(f"udpout:127.0.0.1:{e.port}",
                                        source_system=1, source_component=191)
    ts = good.m.mav.signing.timestamp + 3600 * 100_000  # +1 h in 10 us units
    forger.setup_signing(read_key(keys[1]), sign_outgoing=True, initial_timestamp=ts,
                         link_id=good.m.mav.signing.link_id)
    for _ in range(20):
        forger.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                     0, 0, 0, 0, 0)
    assert good.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert e.close()["bad_signature"] >= 20


def test_signing_not_required_accepts_unsigned_but_counts(
        emulator: Callable[..., VehicleEmulator], keys: tuple[Path, Path]) -> None:
    e = emulator("flavor=px4", f"signing_key_file={keys[0]}", "signing_required=false")
    plain = Link(e)
    plain.recv("HEARTBEAT")
    assert plain.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    c = e.close()
    assert c["unsigned_accepted"] >= 2 and c["unsigned_refused"] == 0


def test_open_key_file_is_refused(emulator: Callable[..., VehicleEmulator], keys: tuple[Path, Path]) -> None:
    os.chmod(keys[0], 0o644)
    argv = [sys.executable, "-m", "services.cli.main", "run", "vehicle.emulator",
            "--set", f"signing_key_file={keys[0]}"]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "chmod 600" in r.stderr
