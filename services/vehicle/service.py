"""The autopilot over MAVLink (pymavlink): PX4 offboard or ArduPilot guided.

- Companion heartbeat (component 191, onboard computer) at 1 Hz.
- Setpoints: SET_POSITION_TARGET_LOCAL_NED, velocity + yaw rate (type_mask 1479), frame
  LOCAL_NED for ``vehicle/cmd`` WORLD and BODY_NED for BODY, streamed at ``setpoint_rate_hz``
  (>= 20 Hz) from start-up, so the stream runs before any switch to OFFBOARD.
- Modes and arming by COMMAND_LONG, each confirmed by COMMAND_ACK (retried up to
  ``command_retries``). It never arms unless ``operator/cmd`` says ARM. OFFBOARD is requested only
  once the stream has run ``offboard_min_stream_s``, and retried while the autopilot answers
  TEMPORARILY_REJECTED.
- Telemetry (HEARTBEAT, ATTITUDE_QUATERNION or ATTITUDE, LOCAL_POSITION_NED, SYS_STATUS;
  requested with SET_MESSAGE_INTERVAL, which ArduPilot needs) -> ``vehicle/state`` in ``world``
  / ``uav`` (FLU). NED/FRD <-> world/FLU happens here only (:mod:`tdacm.devices.mavlink_frames`).
- A ``vehicle/cmd`` older than ``cmd_timeout_s`` gives zero-velocity hold; after
  ``failsafe_after_s`` more, the ``failsafe`` action (hold, position, land). ``safety/state`` HOLD
  holds too, and so does a missing one or one older than ``safety_deadline_s`` (fail closed:
  services/runtime/safety_gate.py; the service starts holding), RETREAT backs off at
  ``retreat_speed`` along the supervisor's ``retreat_direction``
  (the wall normal, world), FAILSAFE triggers the failsafe.
- Optional: ``mocap/pose`` object ``mocap_object`` -> VISION_POSITION_ESTIMATE.
- MAVLink 2 signing with the key in ``signing_key_file`` (:mod:`services.vehicle.signing`):
  everything sent is signed; with ``signing_required`` whatever the autopilot sends unsigned or
  badly signed is dropped (health fault ``mavlink_signature``).
- At start-up it reads the autopilot's offboard-loss parameters (PARAM_REQUEST_READ): PX4
  ``COM_OF_LOSS_T`` and ``COM_OBL_RC_ACT``, ArduPilot ``GUID_TIMEOUT``. Until they are read and
  inside ``offboard_loss_timeout_range_s`` / ``offboard_loss_actions``, ARM and OFFBOARD are
  refused (health fault ``autopilot_params`` with the values).
- DISARM is sent unforced: PX4 refuses it while not landed (``command_rejected``); LAND first.
  The service never sends the force magic (21196): dropping an aircraft in contact is not an
  operator command here.
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from schemas import codec, safety_pb2, vehicle_pb2
from services.runtime import Service, run_service
from services.runtime.commands import only_safer
from services.runtime.safety_gate import SafetyGate
from services.vehicle.settings import VehicleSettings
from services.vehicle.signing import read_key, verify_before_timestamp
from tdacm.devices import mavlink_frames as mf

Op = safety_pb2.OperatorCommand
MAV_COMP_ID_ONBOARD_COMPUTER = 191
COM_OBL_RC_ACT_NAMES = {0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land",
                        5: "Hold", 6: "Terminate", 7: "Disarm"}


@dataclass
class _Pending:
    command: int
    params: list[float]
    sent: float
    tries: int
    what: str


class VehicleService(Service[VehicleSettings]):
    name = "vehicle"
    settings_type = VehicleSettings

    def setup(self) -> None:
        s = self.settings
        self.px4 = s.flavor == "px4"
        # MAVLink 2 from the first byte: without MAVLINK20, mavutil starts in MAVLink 1 and
        # switches on the first MAVLink 2 byte it hears by making a new MAVLink object, which
        # drops the signing set up below (pymavlink 2.4.x, mavfile.auto_mavlink_version)
        os.environ["MAVLINK20"] = "1"
        self.conn = mavutil.mavlink_connection(
            s.url, baud=s.baud, source_system=s.source_system,
            source_component=MAV_COMP_ID_ONBOARD_COMPUTER, dialect="common", autoreconnect=True)
        self._tx = threading.Lock()
        self._rx: deque[Any] = deque(maxlen=1000)
        self.t_stream = time.monotonic()
        self.hb_mono: float | None = None
        self.custom_mode = 0
        self.armed = False
        self.mode = ""
        self.R_w_uav = np.eye(3)
        self.omega_flu = np.zeros(3)
        self.p_w = np.zeros(3)
        self.v_w = np.zeros(3)
        self.battery = 0.0
        self.have_quat = False
        self.pending: dict[int, _Pending] = {}
        self.want_offboard_until = 0.0
        self.failsafe_done = False
        self.was_offboard = False
        self.offboard_lost = False
        self.safety_level = safety_pb2.SafetyState.HOLD  # until a fresh safety/state says more
        self.retreat_w = np.zeros(3)
        self.telemetry_requested = False
        self.params: dict[str, float | int] = {}
        self.param_names = ["COM_OF_LOSS_T", "COM_OBL_RC_ACT"] if self.px4 else ["GUID_TIMEOUT"]
        self.param_requests = 0
        self.param_next_request = 0.0
        self.params_timed_out = False
        self.sig_rejects = 0
        self.sig_rejects_seen = 0
        self.sig_reject_mono = 0.0
        self._seen_badsig = 0
        if s.signing_key_file:
            self.conn.setup_signing(read_key(s.signing_key_file), sign_outgoing=True,
                                    allow_unsigned_callback=self._allow_unsigned)
            verify_before_timestamp(self.conn.mav)
            self.log.info("MAVLink 2 signing on (%s)", "required" if s.signing_required
                          else "unsigned messages accepted")
        else:
            self.log.warning("MAVLink link is UNSIGNED (no signing_key_file): anyone on the "
                             "link can command the autopilot")
        self.pub = self.publisher("vehicle/state", vehicle_pb2.VehicleState)
        self.cmd = self.subscribe("vehicle/cmd", vehicle_pb2.VehicleCommand, queue=1,
                                  stale_after_s=s.cmd_timeout_s, newer_only=True,
                                  safe=only_safer)
        self.subscribe("operator/cmd", Op, self.on_operator, queue=16, newer_only=True,
                       safe=only_safer)
        # on_stale: at the deadline the hold set-point goes out at once, not at the next tick
        self.safety = SafetyGate(self, s.safety_deadline_s, handler=self.on_safety,
                                 on_stale=lambda: self.send_setpoint(0))
        if s.mocap_object:
            self.subscribe("mocap/pose", FrameTransforms, self.on_mocap, queue=1)
        self.every(1.0 / s.setpoint_rate_hz, self.send_setpoint)
        self.every(1.0, self.send_heartbeat)
        self.every(1.0 / s.state_rate_hz, self.publish_state)
        self.every(0.05, self.supervise)
        self.spawn(self.rx_loop)

    # -- MAVLink I/O ---------------------------------------------------------------------------
    def rx_loop(self) -> None:
        """Receive on its own thread; messages are handled on the loop thread."""
        while not self.stopping.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, mav.MAVError) as e:
                self.health.count("mavlink_rx_errors")
                self.log.warning("MAVLink receive: %s", e)
                time.sleep(0.05)
                continue
            if m is not None and m.get_type() != "BAD_DATA":
                self._rx.append(m)
                self.wake()

    def _allow_unsigned(self, mav_: Any, msg_id: int) -> bool:
        """pymavlink: an unsigned or badly signed message arrived (receive thread)."""
        bad = mav_.signing.badsig_count != self._seen_badsig
        self._seen_badsig = mav_.signing.badsig_count
        ok = not self.settings.signing_required
        if ok:
            self.health.count("mavlink_unsigned_accepted")
            return True
        self.health.count("mavlink_bad_signature" if bad else "mavlink_unsigned_refused")
        self.sig_rejects += 1
        return False

    def on_idle(self) -> None:
        while self._rx:
            self.handle(self._rx.popleft())

    def _send(self, fn: str, *args: Any) -> None:
        with self._tx:
            try:
                getattr(self.conn.mav, fn)(*args)
            except OSError as e:
                self.health.count("mavlink_tx_errors")
                self.health.set_fault("mavlink_tx", True, str(e))

    def command(self, command: int, params: list[float], what: str) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.pending[command] = _Pending(command, p, time.monotonic(), 1, what)
        self._send("command_long_send", self.settings.target_system,
                   self.settings.target_component, command, 0, *p)
        self.health.count(f"commands.{what}")

    def handle(self, m: Any) -> None:
        s = self.settings
        if m.get_srcSystem() != s.target_system:
            return
        t = m.get_type()
        if t == "HEARTBEAT" and m.get_srcComponent() == s.target_component:
            if m.type in (mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            now = time.monotonic()
            if self.hb_mono is not None and now - self.hb_mono >= s.link_timeout_s:
                self.params.clear()  # back after a loss (maybe rebooted): read them again
                self.param_requests, self.params_timed_out = 0, False
            self.hb_mono = now
            self.custom_mode = int(m.custom_mode)
            self.armed = bool(m.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = (mf.px4_mode_name(self.custom_mode) if self.px4
                         else mf.ardupilot_mode_name(self.custom_mode))
            if not self.telemetry_requested:
                self.request_telemetry()
        elif t == "ATTITUDE_QUATERNION":
            self.have_quat = True
            R_ned_frd = mf.quat_wxyz_to_R([m.q1, m.q2, m.q3, m.q4])
            self.R_w_uav = mf.R_world_uav_from_ned(R_ned_frd, s.world_convention)
            self.omega_flu = mf.frd_to_flu([m.rollspeed, m.pitchspeed, m.yawspeed])
        elif t == "ATTITUDE" and not self.have_quat:
            R_ned_frd = mf.euler_zyx_to_R(m.roll, m.pitch, m.yaw)
            self.R_w_uav = mf.R_world_uav_from_ned(R_ned_frd, s.world_convention)
            self.omega_flu = mf.frd_to_flu([m.rollspeed, m.pitchspeed, m.yawspeed])
        elif t == "LOCAL_POSITION_NED":
            self.p_w = mf.ned_to_world([m.x, m.y, m.z], s.world_convention)  # not protobuf: MAVLink
            self.v_w = mf.ned_to_world([m.vx, m.vy, m.vz], s.world_convention)
        elif t == "SYS_STATUS":
            self.battery = m.voltage_battery / 1000.0 if m.voltage_battery != 65535 else 0.0
        elif t == "COMMAND_ACK":
            self.on_ack(int(m.command), int(m.result))
        elif t == "STATUSTEXT":
            self.log.info("autopilot: %s", m.text)
        elif t == "PARAM_VALUE":
            self.on_param(m)

    def on_param(self, m: Any) -> None:
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else str(m.param_id)
        if name not in self.param_names:
            return
        value: float | int = float(m.param_value)
        if m.param_type == mav.MAV_PARAM_TYPE_INT32 and self.px4:
            # PX4 sends an int32 as its bytes in the float field, ArduPilot as a float (cast)
            value = struct.unpack("<i", struct.pack("<f", m.param_value))[0]
        elif not math.isfinite(value):
            self.health.count("param_nonfinite")
            return
        elif m.param_type == mav.MAV_PARAM_TYPE_INT32:
            value = round(value)
        if self.params.get(name) != value:
            self.log.info("autopilot parameter %s = %s", name, value)
        self.params[name] = value
        self.health.count("param_values")

    def params_problem(self) -> str:
        """Why the offboard-loss parameters do not allow arming ("" when they do)."""
        s = self.settings
        if not s.check_autopilot_params:
            return ""
        missing = [n for n in self.param_names if n not in self.params]
        if missing:
            return ("no PARAM_VALUE" if self.params_timed_out else "not read yet") + \
                f" for {', '.join(missing)}"
        lo, hi = s.offboard_loss_timeout_range_s
        timeout_name = self.param_names[0]
        t = float(self.params[timeout_name])
        problems = []
        if not lo <= t <= hi:
            problems.append(f"{timeout_name}={t:g} s outside [{lo:g}, {hi:g}] s")
        if self.px4:
            a = int(self.params["COM_OBL_RC_ACT"])
            if a not in s.offboard_loss_actions:
                allowed = ", ".join(f"{x} {COM_OBL_RC_ACT_NAMES.get(x, '?')}"
                                    for x in s.offboard_loss_actions)
                problems.append(f"COM_OBL_RC_ACT={a} ({COM_OBL_RC_ACT_NAMES.get(a, '?')}) not "
                                f"in [{allowed}]")
        return "; ".join(problems)

    def request_params(self, now: float) -> None:
        """PARAM_REQUEST_READ for each offboard-loss parameter not yet read; resent every
        ``command_timeout_s``; after ``command_retries`` resends the fault is raised (and the
        requests go on, so a late autopilot clears it)."""
        s = self.settings
        missing = [n for n in self.param_names if n not in self.params]
        if not s.check_autopilot_params or not missing or now < self.param_next_request:
            return
        for n in missing:
            self._send("param_request_read_send", s.target_system, s.target_component,
                       n.encode(), -1)
        self.param_requests += 1
        self.params_timed_out = self.param_requests > s.command_retries + 1
        self.param_next_request = now + s.command_timeout_s
        self.health.count("param_requests")

    def on_ack(self, command: int, result: int) -> None:
        p = self.pending.pop(command, None)
        what = p.what if p else str(command)
        if result == mav.MAV_RESULT_ACCEPTED:
            self.health.count(f"acks.{what}.accepted")
            self.health.set_fault("command_rejected", False)
            if what == "offboard":
                self.want_offboard_until = 0.0
            return
        self.health.count(f"acks.{what}.rejected")
        try:
            rname = mav.enums["MAV_RESULT"][result].name
        except KeyError:
            rname = f"MAV_RESULT {result}"
        if what == "offboard" and result == mav.MAV_RESULT_TEMPORARILY_REJECTED and \
                time.monotonic() < self.want_offboard_until:
            return  # supervise() asks again
        self.want_offboard_until = 0.0 if what == "offboard" else self.want_offboard_until
        hint = " (PX4 refuses an unforced disarm while not landed: LAND first)" \
            if what == "disarm" and result == mav.MAV_RESULT_TEMPORARILY_REJECTED else ""
        self.health.set_fault("command_rejected", True, f"{what}: {rname}{hint}")
        self.log.warning("autopilot rejected %s (%s)%s", what, rname, hint)

    def request_telemetry(self) -> None:
        self.telemetry_requested = True
        interval_us = 1e6 / self.settings.telemetry_rate_hz
        for msg_id, us in [(mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, interval_us),
                           (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us),
                           (mav.MAVLINK_MSG_ID_SYS_STATUS, 5e5)]:
            self._send("command_long_send", self.settings.target_system,
                       self.settings.target_component, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                       msg_id, us, 0, 0, 0, 0, 0)

    # -- bus inputs ----------------------------------------------------------------------------
    def on_operator(self, msg: safety_pb2.OperatorCommand) -> None:
        self.log.info("operator: %s from %s", Op.Action.Name(msg.action), msg.source or "?")
        if msg.action in (Op.ARM, Op.OFFBOARD):
            why = self.params_problem()
            if why:  # the autopilot's own failsafe would not be the one we rely on
                self.health.count("arm_refused")
                self.health.set_fault("autopilot_params", True,
                                      f"{Op.Action.Name(msg.action)} refused: {why}")
                self.log.warning("refusing %s: autopilot parameters: %s",
                                 Op.Action.Name(msg.action), why)
                return
        if msg.action == Op.ARM:
            self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], "arm")
        elif msg.action == Op.DISARM:
            self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0.0], "disarm")
        elif msg.action == Op.OFFBOARD:
            self.want_offboard_until = time.monotonic() + self.settings.offboard_retry_s
            self.failsafe_done = False
            self.offboard_lost = False
        elif msg.action == Op.LAND:
            self.command(mav.MAV_CMD_NAV_LAND, [], "land")

    def on_safety(self, msg: safety_pb2.SafetyState) -> None:
        d = codec.decode_vector3(msg.retreat_direction, finite=False)  # NaN: no direction
        n = float(np.linalg.norm(d))
        self.retreat_w = d / n if n > 1e-9 else np.zeros(3)

    def on_mocap(self, msg: FrameTransforms) -> None:
        s = self.settings
        for tf in msg.transforms:
            if tf.child_frame_id != s.mocap_object:
                continue
            t, q = codec.decode_transform(tf, finite=False)  # quat_wxyz_to_R refuses a bad one
            R_w_obj = mf.quat_wxyz_to_R(q[[3, 0, 1, 2]])
            roll, pitch, yaw = mf.R_to_euler_zyx(mf.R_ned_frd_from_world(R_w_obj,
                                                                         s.world_convention))
            p = mf.world_to_ned(t, s.world_convention)
            usec = codec.decode_timestamp(tf.timestamp) // 1000
            self._send("vision_position_estimate_send", usec, *p, roll, pitch, yaw)
            self.health.count("vision_forwarded")

    # -- timers --------------------------------------------------------------------------------
    def offboard_now(self) -> bool:
        if self.px4:
            return mf.px4_decode_custom_mode(self.custom_mode)[0] == mf.Px4MainMode.OFFBOARD
        return self.custom_mode == mf.ArduCopterMode.GUIDED

    def send_heartbeat(self, now_ns: int) -> None:
        self._send("heartbeat_send", mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                   0, 0, mav.MAV_STATE_ACTIVE)

    def _obey(self) -> int:
        """The supervisor's level while fresh, else HOLD (fail closed)."""
        self.safety_level = int(self.safety.decide().level)
        return self.safety_level

    def setpoint(self) -> tuple[int, np.ndarray, float, bool]:
        """``(frame, v (3,) m/s in that MAVLink frame, yaw rate about down, holding)``."""
        s = self.settings
        msg = self.cmd.latest
        self._obey()
        if self.safety_level == safety_pb2.SafetyState.RETREAT and self.retreat_w.any():
            v_back = self.retreat_w * min(s.retreat_speed, s.max_speed)  # off the wall, world
            return mf.MAV_FRAME_LOCAL_NED, mf.world_to_ned(v_back, s.world_convention), 0.0, True
        holding = (msg is None or self.cmd.is_stale() or msg.hold
                   or self.safety_level >= safety_pb2.SafetyState.HOLD)
        if holding or msg is None:
            return mf.MAV_FRAME_LOCAL_NED, np.zeros(3), 0.0, True
        v = np.clip(codec.decode_vector3(msg.velocity, finite=False), -s.max_speed, s.max_speed)
        r = float(np.clip(msg.yaw_rate, -s.max_yaw_rate, s.max_yaw_rate))
        if msg.frame == vehicle_pb2.VehicleCommand.BODY:
            return mf.MAV_FRAME_BODY_NED, mf.flu_to_frd(v), mf.yaw_rate_world_to_ned(r), False
        return (mf.MAV_FRAME_LOCAL_NED, mf.world_to_ned(v, s.world_convention),
                mf.yaw_rate_world_to_ned(r), False)

    def send_setpoint(self, now_ns: int) -> None:
        frame, v, r, _ = self.setpoint()
        boot_ms = int((time.monotonic() - self.t_stream) * 1000) & 0xFFFFFFFF
        self._send("set_position_target_local_ned_send", boot_ms, self.settings.target_system,
                   self.settings.target_component, frame, mf.TYPEMASK_VELOCITY_YAW_RATE,
                   0.0, 0.0, 0.0, float(v[0]), float(v[1]), float(v[2]), 0.0, 0.0, 0.0, 0.0, r)

    def supervise(self, now_ns: int) -> None:
        s, now = self.settings, time.monotonic()
        link_ok = self.hb_mono is not None and now - self.hb_mono < s.link_timeout_s
        self.health.set_fault("link_lost", not link_ok and self.hb_mono is not None,
                              f"no autopilot heartbeat for {s.link_timeout_s} s")
        if self.sig_rejects != self.sig_rejects_seen:
            self.sig_rejects_seen = self.sig_rejects
            self.sig_reject_mono = now
        self.health.set_fault("mavlink_signature", self.sig_reject_mono > 0.0
                              and now - self.sig_reject_mono < s.link_timeout_s,
                              f"{self.sig_rejects} messages from the autopilot dropped: "
                              "unsigned or signed with another key")
        if link_ok:
            self.request_params(now)
        why = self.params_problem()
        if why and (self.params_timed_out or not why.startswith("not read")):
            self.health.set_fault("autopilot_params", True, why)
        elif not why:
            self.health.set_fault("autopilot_params", False)
        for p in list(self.pending.values()):  # COMMAND_ACK timeouts: resend, then give up
            if now - p.sent < s.command_timeout_s:
                continue
            if p.tries > s.command_retries:
                del self.pending[p.command]
                self.health.set_fault("command_rejected", True, f"{p.what}: no COMMAND_ACK")
                continue
            p.tries += 1
            p.sent = now
            self._send("command_long_send", s.target_system, s.target_component, p.command,
                       p.tries - 1, *p.params)
        if (self.want_offboard_until > now and link_ok and not self.offboard_now()
                and now - self.t_stream >= s.offboard_min_stream_s
                and mav.MAV_CMD_DO_SET_MODE not in self.pending):
            params = ([mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.Px4MainMode.OFFBOARD, 0]
                      if self.px4 else
                      [mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.ArduCopterMode.GUIDED])
            self.command(mav.MAV_CMD_DO_SET_MODE, [float(x) for x in params], "offboard")
        offboard = self.offboard_now()
        if self.was_offboard and not offboard and not self.failsafe_done:
            self.offboard_lost = True  # the autopilot left offboard by itself (loss timeout)
            self.health.count("offboard_lost")
            self.log.warning("the autopilot left offboard control (now %s)", self.mode)
        if offboard:
            self.offboard_lost = False
        self.health.set_fault("offboard_lost", self.offboard_lost,
                              f"autopilot left offboard, now {self.mode}")
        self.was_offboard = offboard
        # stale command: hold (zero velocity) now; the failsafe after failsafe_after_s more
        stale_for = self.cmd.age_s() - s.cmd_timeout_s if self.cmd.latest is not None else -1.0
        self.health.set_fault("stale_command", stale_for >= 0.0,
                              f"vehicle/cmd older than {s.cmd_timeout_s} s: zero-velocity hold")
        failsafe = ((stale_for >= s.failsafe_after_s)
                    or self._obey() == safety_pb2.SafetyState.FAILSAFE)
        if failsafe and offboard and self.armed and not self.failsafe_done:
            self.trigger_failsafe()
        if not failsafe:
            self.failsafe_done = False
        self.health.set_fault("failsafe", failsafe and self.failsafe_done,
                              f"failsafe '{s.failsafe}' after stale vehicle/cmd or safety")

    def trigger_failsafe(self) -> None:
        self.failsafe_done = True
        self.want_offboard_until = 0.0
        action = self.settings.failsafe
        self.log.warning("failsafe: %s", action)
        if action == "land":
            self.command(mav.MAV_CMD_NAV_LAND, [], "failsafe_land")
        elif action == "position":
            params = ([mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.Px4MainMode.POSCTL, 0]
                      if self.px4 else
                      [mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.ArduCopterMode.LOITER])
            self.command(mav.MAV_CMD_DO_SET_MODE, [float(x) for x in params], "failsafe_position")

    def publish_state(self, now_ns: int) -> None:
        now = time.monotonic()
        link_ok = self.hb_mono is not None and now - self.hb_mono < self.settings.link_timeout_s
        q = mf.R_to_quat_wxyz(self.R_w_uav)
        w = self.omega_flu
        if not all(math.isfinite(x) for x in (*q, *self.p_w, *self.v_w, *w)):
            self.health.count("nonfinite_telemetry")
            return
        body = codec.Twist(angular=w, linear=self.R_w_uav.T @ self.v_w)  # uav (FLU)
        self.pub.put(codec.vehicle_state(
            now_ns, self.p_w, (q[1], q[2], q[3], q[0]), body, self.v_w, mode=self.mode,
            armed=self.armed, offboard=self.offboard_now() and link_ok, link_ok=link_ok,
            battery_voltage=self.battery))

    def teardown(self) -> None:
        conn = getattr(self, "conn", None)
        if conn is not None:
            time.sleep(0.06)  # the receive thread returns within one recv timeout
            conn.close()


def main(argv: list[str] | None = None) -> int:
    return run_service(VehicleService, argv)
