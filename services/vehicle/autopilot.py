"""PX4-like and ArduPilot-like autopilots over MAVLink 2 / UDP on loopback (emulator core).

Both follow the documented rules that a companion computer meets:

PX4 (``flavor="px4"``)
  - HEARTBEAT from component 1 at 1 Hz, autopilot PX4, ``custom_mode = main<<16 | sub<<24``.
  - MAV_CMD_DO_SET_MODE (176, param1 = custom-mode flag, param2 = main, param3 = sub) and
    MAV_CMD_COMPONENT_ARM_DISARM (400) answered with COMMAND_ACK.
  - HEARTBEAT ``base_mode`` as PX4's HEARTBEAT stream sets it: CUSTOM_MODE_ENABLED always,
    SAFETY_ARMED when armed, MANUAL_INPUT_ENABLED + STABILIZE_ENABLED in the manual modes
    (MANUAL, ALTCTL, POSCTL, STABILIZED; ACRO only MANUAL_INPUT), AUTO + GUIDED + STABILIZE in
    AUTO.*, STABILIZE in OFFBOARD (velocity setpoints enable attitude control).
  - OFFBOARD is refused (MAV_RESULT_TEMPORARILY_REJECTED) unless the last setpoint
    (SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET) is younger than ``COM_OF_LOSS_T``
    (commander ``offboardCheck``: one fresh setpoint is enough, as MAVSDK's start sequence
    expects). In OFFBOARD, a last setpoint older than ``COM_OF_LOSS_T`` triggers the
    ``COM_OBL_RC_ACT`` action (0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold,
    6 Terminate and 7 Disarm both disarm here).
  - An unforced disarm while not landed is refused (TEMPORARILY_REJECTED, "Disarming denied:
    not landed"); ``param2 = 21196`` forces it (``Commander::disarm``).
  - Parameters ``COM_OF_LOSS_T`` (REAL32, s) and ``COM_OBL_RC_ACT`` (INT32, sent bytewise in
    the float field, as PX4 does) by PARAM_REQUEST_READ / PARAM_REQUEST_LIST -> PARAM_VALUE.
  - Answers MAV_CMD_REQUEST_MESSAGE (512) for AUTOPILOT_VERSION and HOME_POSITION, and
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (520) / MAV_CMD_GET_HOME_POSITION (410).
  - Streams ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, SYS_STATUS,
    EXTENDED_SYS_STATE by default; SET_MESSAGE_INTERVAL (511) changes the rates.

ArduPilot (``flavor="ardupilot"``)
  - HEARTBEAT with autopilot ARDUPILOTMEGA and the ArduCopter mode number (GUIDED = 4).
  - Modes by DO_SET_MODE (param2 = mode) or SET_MODE; arming by command 400.
  - Velocity targets are followed in GUIDED only and time out after ``GUID_TIMEOUT`` (3 s by
    default; the copter stops). ``GUID_TIMEOUT`` (REAL32, s) is served as a parameter.
  - ``base_mode``: STABILIZE + MANUAL_INPUT + CUSTOM_MODE always, GUIDED in the modes with
    horizontal position control, SAFETY_ARMED when armed.
  - No telemetry except HEARTBEAT until SET_MESSAGE_INTERVAL (511) asks for it.

MAVLink 2 signing (``signing_key_file``, format in :mod:`services.vehicle.signing`): outgoing
messages are signed; incoming ones are checked, and with ``signing_required`` a message that is
unsigned or badly signed is dropped before it is handled (counted as ``unsigned_refused`` or
``bad_signature``, ``commands_refused`` for commands and setpoints among them). The counters
are logged and, at exit, printed as one JSON line on stdout by the standalone emulator.

The vehicle is a kinematic point with first-order velocity response in LOCAL_NED; in
hardware-in-the-loop use, :meth:`AutopilotEmulator.set_external_state` replaces it by the
simulator's state and :attr:`AutopilotEmulator.on_setpoint` hands received setpoints out.
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from services.vehicle.autopilot_config import (
    COMMAND_MSG_IDS,
    PEER_TIMEOUT_S,
    PX4_DEFAULT_RATES_HZ,
    PX4_FORCE_MAGIC,
    PX4_OFFBOARD_LOSS_MODES,
    AutopilotConfig,
    Setpoint,
)
from services.vehicle.autopilot_telemetry import AutopilotTelemetry
from tdacm.devices import mavlink_frames as mf

log = logging.getLogger(__name__)

__all__ = ["AutopilotConfig", "AutopilotEmulator", "Setpoint"]


class AutopilotEmulator(AutopilotTelemetry):
    """One autopilot on a UDP socket; ``port`` holds the bound port after construction."""

    def __init__(self, config: AutopilotConfig | None = None) -> None:
        self.config = c = config or AutopilotConfig()
        self.px4 = c.flavor == "px4"
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((c.host, c.port))
        self.sock.settimeout(0.05)
        self.host, self.port = self.sock.getsockname()[:2]
        self.mav = mav.MAVLink(None, srcSystem=c.system_id, srcComponent=1)
        self.mav.robust_parsing = True
        self._seen_badsig = 0
        if c.signing_key_file:
            from services.vehicle.signing import read_key, verify_before_timestamp
            sg = self.mav.signing
            sg.secret_key = read_key(c.signing_key_file)
            sg.sign_outgoing = True
            sg.link_id = 0
            # 10 us units since 2015-01-01, as mavutil.setup_signing starts it
            sg.timestamp = int((max(time.time(), 1420070400) - 1420070400) * 1e5)
            sg.allow_unsigned_callback = self._allow_unsigned
            verify_before_timestamp(self.mav)
        self._peers: dict[tuple[str, int], float] = {}
        if c.remote:
            h, _, p = c.remote.rpartition(":")
            self._remote: tuple[str, int] | None = (h, int(p))
        else:
            self._remote = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._t0 = time.monotonic()
        # vehicle state, LOCAL_NED / FRD
        self.armed = c.initial_altitude_m > 0
        self.custom_mode = (mf.px4_custom_mode(mf.Px4MainMode.POSCTL) if self.px4
                            else int(mf.ArduCopterMode.STABILIZE))
        self.p_ned = np.array([0.0, 0.0, -c.initial_altitude_m])
        self.v_ned = np.zeros(3)
        self.yaw = 0.0
        self.yaw_rate = 0.0
        self.R_ned_frd = np.eye(3)
        self.omega_frd = np.zeros(3)
        self.external = False
        self.setpoint: Setpoint | None = None
        self.stream_start: float | None = None
        self.rates_hz: dict[int, float] = dict(PX4_DEFAULT_RATES_HZ) if self.px4 else {}
        self._next_due: dict[int, float] = {}
        self.on_setpoint: Callable[[Setpoint], None] | None = None
        self.counters: dict[str, int] = {"rx": 0, "tx": 0, "setpoints": 0, "acks": 0,
                                         "offboard_denied": 0, "offboard_lost": 0,
                                         "guided_timeouts": 0, "disarm_denied": 0,
                                         "param_reads": 0, "unsigned_refused": 0,
                                         "unsigned_accepted": 0, "bad_signature": 0,
                                         "commands_refused": 0}
        self.statustexts: list[str] = []
        self._requester = (0, 0)

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> AutopilotEmulator:
        for target, name in [(self._rx_loop, "mav-rx"), (self._loop, "mav-loop")]:
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        log.info("%s autopilot emulator on udp %s:%d", self.config.flavor, self.host, self.port)
        return self

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self.sock.close()

    def __enter__(self) -> AutopilotEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state -------------------------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic()

    def time_boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def mode_name(self) -> str:
        return (mf.px4_mode_name(self.custom_mode) if self.px4
                else mf.ardupilot_mode_name(self.custom_mode))

    def in_offboard(self) -> bool:
        if self.px4:
            return mf.px4_decode_custom_mode(self.custom_mode)[0] == mf.Px4MainMode.OFFBOARD
        return self.custom_mode == mf.ArduCopterMode.GUIDED

    def stream_ok(self, now: float) -> bool:
        """PX4's ``offboardCheck``: the last offboard setpoint is younger than COM_OF_LOSS_T."""
        t = self.stream_start  # time of the last SET_POSITION_TARGET / SET_ATTITUDE_TARGET
        return t is not None and now < t + self.config.offboard_loss_timeout_s

    def landed(self) -> bool:
        """What the land detector says: disarmed, or on the ground (within 5 cm)."""
        return not self.armed or self.p_ned[2] > -0.05

    def set_external_state(self, p_ned: np.ndarray, v_ned: np.ndarray, R_ned_frd: np.ndarray,
                           omega_frd: np.ndarray) -> None:
        """Hardware in the loop: the simulator's state replaces the kinematic vehicle."""
        with self._lock:
            self.external = True
            self.p_ned = np.asarray(p_ned, float).copy()
            self.v_ned = np.asarray(v_ned, float).copy()
            self.R_ned_frd = np.asarray(R_ned_frd, float).copy()
            self.omega_frd = np.asarray(omega_frd, float).copy()
            self.yaw = mf.R_to_euler_zyx(self.R_ned_frd)[2]

    # -- transport ---------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        buf = msg.pack(self.mav)
        now = self.now()
        with self._lock:
            targets = [a for a, t in self._peers.items() if now - t < PEER_TIMEOUT_S]
        if self._remote is not None and self._remote not in targets:
            targets.append(self._remote)
        for addr in targets:
            with contextlib.suppress(OSError):
                self.sock.sendto(buf, addr)
                self.counters["tx"] += 1

    def _allow_unsigned(self, m: Any, msg_id: int) -> bool:
        """pymavlink's callback for an unsigned (or badly signed) message: count it, and accept
        it only when signing is not required."""
        bad = m.signing.badsig_count != self._seen_badsig
        self._seen_badsig = m.signing.badsig_count
        ok = not self.config.signing_required
        name = "bad_signature" if bad else ("unsigned_accepted" if ok else "unsigned_refused")
        self.counters[name] += 1
        if not ok and msg_id in COMMAND_MSG_IDS:
            self.counters["commands_refused"] += 1
        return ok

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(4096)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            with self._lock:
                self._peers[addr] = self.now()
            try:
                msgs = self.mav.parse_buffer(data) or []
            except mav.MAVError:
                continue
            for m in msgs:
                self.counters["rx"] += 1
                try:
                    with self._lock:
                        self._dispatch(m)
                except Exception:  # a malformed message must not stop the autopilot
                    self.counters["rx_errors"] = self.counters.get("rx_errors", 0) + 1
                    log.exception("autopilot: failed on %s", m.get_type())

    # -- message handling ----------------------------------------------------------------------
    def _ack(self, command: int, result: int) -> None:
        self.counters["acks"] += 1
        ts, tc = self._requester
        self._send(self.mav.command_ack_encode(command, result, 0, 0, ts, tc))

    def statustext(self, text: str, severity: int = mav.MAV_SEVERITY_WARNING) -> None:
        self.statustexts.append(text)
        log.info("autopilot: %s", text)
        self._send(self.mav.statustext_encode(severity, text.encode()[:50]))

    def _dispatch(self, m: Any) -> None:
        t = m.get_type()
        sysid_ok = getattr(m, "target_system", self.config.system_id) in (0, self.config.system_id)
        if t in ("COMMAND_LONG", "COMMAND_INT") and sysid_ok:
            params = [0.0 if math.isnan(x) else float(x)
                      for x in (m.param1, m.param2, m.param3, m.param4)]
            self._requester = (m.get_srcSystem(), m.get_srcComponent())
            self._command(int(m.command), params)
        elif t == "SET_POSITION_TARGET_LOCAL_NED" and sysid_ok:
            self._setpoint(m)
        elif t == "SET_ATTITUDE_TARGET" and sysid_ok and self.px4:
            self._note_stream(self.now())
        elif t == "VISION_POSITION_ESTIMATE":
            self.counters["vision"] = self.counters.get("vision", 0) + 1
            if self.config.vision_fusion and not self.external:
                self.p_ned = np.array([m.x, m.y, m.z], dtype=float)  # not protobuf: MAVLink
                self.yaw = float(m.yaw)
        elif t == "SET_MODE" and m.target_system == self.config.system_id:
            self._set_mode(int(m.base_mode), int(m.custom_mode), None)
        elif t == "PARAM_REQUEST_READ" and sysid_ok:
            self._param_read(m.param_id, int(m.param_index))
        elif t == "PARAM_REQUEST_LIST" and sysid_ok:
            for i in range(len(self.params())):
                self._send_param(i)

    def _note_stream(self, now: float) -> None:
        self.stream_start = now  # PX4 publishes offboard_control_mode on each setpoint

    def _setpoint(self, m: Any) -> None:
        now = self.now()
        self._note_stream(now)
        self.counters["setpoints"] += 1
        sp = Setpoint(frame=int(m.coordinate_frame), type_mask=int(m.type_mask),
                      velocity=(float(m.vx), float(m.vy), float(m.vz)), yaw=float(m.yaw),
                      yaw_rate=float(m.yaw_rate), received=now)
        if not self.px4 and not (self.custom_mode == mf.ArduCopterMode.GUIDED and self.armed):
            return  # ArduPilot ignores guided targets outside GUIDED
        self.setpoint = sp
        if self.on_setpoint is not None:
            self.on_setpoint(sp)

    def _command(self, cmd: int, p: list[float]) -> None:
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            self._set_mode(int(p[0]), int(p[1]), int(p[2]), ack=True)
        elif cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            self._arm(p[0] > 0.5, force=round(p[1]) == PX4_FORCE_MAGIC)
        elif cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(p[0])
            builder = self._builders().get(msg_id)
            if builder is None:
                self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)
            else:
                self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
                self._send(builder())
        elif cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
            self._send(self._autopilot_version())
        elif cmd == mav.MAV_CMD_GET_HOME_POSITION:
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
            self._send(self._home_position())
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if msg_id not in self._builders():
                self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)
                return
            if interval_us < 0:
                self.rates_hz.pop(msg_id, None)
            elif interval_us == 0:
                default = PX4_DEFAULT_RATES_HZ.get(msg_id, 0.0) if self.px4 else 0.0
                self.rates_hz[msg_id] = default
            else:
                self.rates_hz[msg_id] = 1e6 / interval_us
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
        elif cmd == mav.MAV_CMD_NAV_LAND:
            if self.px4:
                self.custom_mode = mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LAND)
            else:
                self.custom_mode = int(mf.ArduCopterMode.LAND)
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)

    def _set_mode(self, base: int, main: int, sub: int | None, ack: bool = False) -> None:
        now = self.now()
        cmd = mav.MAV_CMD_DO_SET_MODE
        if not base & mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if ack:
                self._ack(cmd, mav.MAV_RESULT_DENIED)
            return
        if self.px4:
            if sub is None:  # SET_MODE carries the full custom_mode
                main, sub = mf.px4_decode_custom_mode(main)
            if main not in {int(x) for x in mf.Px4MainMode}:
                if ack:
                    self._ack(cmd, mav.MAV_RESULT_DENIED)
                return
            if main == mf.Px4MainMode.OFFBOARD and not self.stream_ok(now):
                self.counters["offboard_denied"] += 1
                self.statustext("Switching to Offboard is currently not available")
                if ack:
                    self._ack(cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self.custom_mode = mf.px4_custom_mode(main, sub if main == mf.Px4MainMode.AUTO else 0)
        else:
            if main not in {int(x) for x in mf.ArduCopterMode}:
                if ack:
                    self._ack(cmd, mav.MAV_RESULT_DENIED)
                return
            self.custom_mode = main
            if main == mf.ArduCopterMode.GUIDED:
                self.setpoint = None  # GUIDED starts by holding position
        if ack:
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)

    def _arm(self, arm: bool, force: bool) -> None:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if not arm:
            if self.px4 and self.armed and not force and not self.landed():
                self.counters["disarm_denied"] += 1
                self.statustext("Disarming denied: not landed", mav.MAV_SEVERITY_CRITICAL)
                self._ack(cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self.armed = False
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
            return
        # PX4 runs the arming checks for an external command even when forced
        if self.px4 and self.in_offboard() and not self.stream_ok(self.now()):
            self._ack(cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        if not self.px4 and self.custom_mode in (mf.ArduCopterMode.RTL, mf.ArduCopterMode.LAND):
            self._ack(cmd, mav.MAV_RESULT_DENIED)
            return
        self.armed = True
        self._ack(cmd, mav.MAV_RESULT_ACCEPTED)

    # -- the vehicle ---------------------------------------------------------------------------
    def _velocity_target(self, now: float) -> tuple[np.ndarray, float]:
        """The velocity (LOCAL_NED, m/s) and yaw rate (rad/s, about down) the vehicle follows."""
        zero = (np.zeros(3), 0.0)
        if not self.armed:
            return zero
        if self.px4:
            main, sub = mf.px4_decode_custom_mode(self.custom_mode)
            if main == mf.Px4MainMode.AUTO and sub == mf.Px4AutoSubMode.LAND:
                return np.array([0.0, 0.0, 0.5]), 0.0
            if main != mf.Px4MainMode.OFFBOARD:
                return zero
        else:
            if self.custom_mode == mf.ArduCopterMode.LAND:
                return np.array([0.0, 0.0, 0.5]), 0.0
            if self.custom_mode != mf.ArduCopterMode.GUIDED:
                return zero
        sp = self.setpoint
        if sp is None:
            return zero
        if sp.type_mask & (mf.TYPEMASK_VX_IGNORE | mf.TYPEMASK_VY_IGNORE | mf.TYPEMASK_VZ_IGNORE):
            return zero  # only velocity setpoints are emulated
        v = np.array(sp.velocity)
        if sp.frame in (mf.MAV_FRAME_BODY_NED, mf.MAV_FRAME_BODY_OFFSET_NED):
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        yaw_rate = 0.0 if sp.type_mask & mf.TYPEMASK_YAW_RATE_IGNORE else sp.yaw_rate
        if not sp.type_mask & mf.TYPEMASK_YAW_IGNORE:  # yaw setpoint: P loop, 1 rad/s max
            yaw_rate = max(-1.0, min(1.0, 2.0 * math.remainder(sp.yaw - self.yaw, 2 * math.pi)))
        return v, yaw_rate

    def followed_velocity(self) -> tuple[np.ndarray, float, bool]:
        """``(v_ned m/s, yaw_rate rad/s about down, following)``: what the vehicle flies now;
        ``following`` is False when it holds (not armed, not in OFFBOARD/GUIDED, no target)."""
        with self._lock:
            v, r = self._velocity_target(self.now())
            sp = self.setpoint
            following = bool(self.armed and self.in_offboard() and sp is not None)
            return v, r, following

    def _supervise(self, now: float) -> None:
        if self.config.rc_offboard_switch and not self.in_offboard():
            if self.px4 and self.stream_ok(now):
                self.custom_mode = mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)
            elif not self.px4:
                self.custom_mode = int(mf.ArduCopterMode.GUIDED)
        sp = self.setpoint
        if self.px4 and self.in_offboard() and not self.stream_ok(now):
            name, mode = PX4_OFFBOARD_LOSS_MODES[self.config.offboard_loss_action]
            self.counters["offboard_lost"] += 1
            if mode is None:
                self.armed = False
                self.custom_mode = mf.px4_custom_mode(mf.Px4MainMode.POSCTL)
            else:
                self.custom_mode = mode
            self.statustext(f"Offboard control lost, switching to {name} mode")
        if not self.px4 and sp is not None and \
                now - sp.received > self.config.guided_velocity_timeout_s:
            self.setpoint = None
            self.counters["guided_timeouts"] += 1

    def _physics(self, now: float, dt: float) -> None:
        v_sp, r_sp = self._velocity_target(now)
        if self.external:
            return
        a = min(1.0, dt / self.config.velocity_time_constant_s)
        self.v_ned = self.v_ned + a * (v_sp - self.v_ned)
        self.yaw_rate = self.yaw_rate + a * (r_sp - self.yaw_rate)
        self.p_ned = self.p_ned + self.v_ned * dt
        if self.p_ned[2] > 0.0:  # the ground
            self.p_ned[2] = 0.0
            self.v_ned[2] = min(0.0, self.v_ned[2])
            landing = ((self.px4 and mf.px4_decode_custom_mode(self.custom_mode)
                        == (mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LAND))
                       or (not self.px4 and self.custom_mode == mf.ArduCopterMode.LAND))
            if landing and self.armed:
                self.armed = False
                self.statustext("Landing detected, disarmed", mav.MAV_SEVERITY_INFO)
        self.yaw = math.remainder(self.yaw + self.yaw_rate * dt, 2 * math.pi)
        self.R_ned_frd = mf.euler_zyx_to_R(0.0, 0.0, self.yaw)
        self.omega_frd = np.array([0.0, 0.0, self.yaw_rate])

    def _loop(self) -> None:
        dt = 1.0 / self.config.rate_hz
        last = self.now()
        next_hb = last
        while not self._stop.is_set():
            now = self.now()
            with self._lock:
                self._supervise(now)
                self._physics(now, min(now - last, 0.1))
                last = now
                if now >= next_hb:
                    next_hb = now + 1.0
                    self._send(self._heartbeat())
                builders = self._builders()
                for msg_id, rate in list(self.rates_hz.items()):
                    if rate <= 0:
                        continue
                    due = self._next_due.get(msg_id, now)
                    if now >= due:
                        self._next_due[msg_id] = max(due + 1.0 / rate, now)
                        self._send(builders[msg_id]())
            time.sleep(max(0.0, dt - (self.now() - now)))
