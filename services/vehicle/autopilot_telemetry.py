"""What the emulated autopilot sends: HEARTBEAT, the telemetry streams, the one-shot messages
(AUTOPILOT_VERSION, HOME_POSITION) and its parameters, as PX4 or ArduCopter encode them.

A mixin of :class:`services.vehicle.autopilot.AutopilotEmulator`, which holds the state these
read (``mav``, ``config``, ``px4``, ``armed``, ``custom_mode``, the LOCAL_NED / FRD state).
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mav

from tdacm.devices import mavlink_frames as mf

if TYPE_CHECKING:
    import numpy as np

    from services.vehicle.autopilot_config import AutopilotConfig

MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_AUTO_ENABLED = 4


class AutopilotTelemetry:
    """Message builders and the parameter protocol (PARAM_REQUEST_* -> PARAM_VALUE)."""

    mav: Any
    config: AutopilotConfig
    px4: bool
    armed: bool
    custom_mode: int
    counters: dict[str, int]
    p_ned: np.ndarray
    v_ned: np.ndarray
    yaw: float
    R_ned_frd: np.ndarray
    omega_frd: np.ndarray

    _send: Callable[[Any], None]  # the emulator's transport
    time_boot_ms: Callable[[], int]  # the emulator's clock

    def params(self) -> list[tuple[str, float | int, int]]:
        """``(id, value, MAV_PARAM_TYPE)`` of the parameters served, in index order."""
        c = self.config
        if self.px4:
            return [("COM_OF_LOSS_T", float(c.offboard_loss_timeout_s), mav.MAV_PARAM_TYPE_REAL32),
                    ("COM_OBL_RC_ACT", int(c.offboard_loss_action), mav.MAV_PARAM_TYPE_INT32)]
        return [("GUID_TIMEOUT", float(c.guided_velocity_timeout_s), mav.MAV_PARAM_TYPE_REAL32)]

    def _param_read(self, param_id: str, index: int) -> None:
        self.counters["param_reads"] += 1
        names = [p[0] for p in self.params()]
        if index >= 0:
            if index < len(names):
                self._send_param(index)
        elif param_id in names:
            self._send_param(names.index(param_id))
        # an unknown parameter gets no answer here: the requester times out

    def _send_param(self, index: int) -> None:
        plist = self.params()
        name, value, ptype = plist[index]
        if ptype == mav.MAV_PARAM_TYPE_INT32 and self.px4:  # PX4: the int's bytes in the float
            fvalue = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        else:  # ArduPilot (and REAL32): the value as a float
            fvalue = float(value)
        self._send(self.mav.param_value_encode(name.encode(), fvalue, ptype, len(plist), index))

    def _builders(self) -> dict[int, Callable[[], Any]]:
        return {
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_ned,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position_int,
        }

    def base_mode(self) -> int:
        """HEARTBEAT ``base_mode`` as PX4 / ArduCopter compute it (module docstring)."""
        base = mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mf.MAV_MODE_FLAG_SAFETY_ARMED
        if self.px4:
            main = mf.px4_decode_custom_mode(self.custom_mode)[0]
            if main in (mf.Px4MainMode.MANUAL, mf.Px4MainMode.ALTCTL, mf.Px4MainMode.POSCTL,
                        mf.Px4MainMode.STABILIZED, mf.Px4MainMode.RATTITUDE):
                base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
            elif main == mf.Px4MainMode.ACRO:
                base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            elif main == mf.Px4MainMode.AUTO:
                base |= (MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED
                         | MAV_MODE_FLAG_STABILIZE_ENABLED)
            elif main == mf.Px4MainMode.OFFBOARD:
                base |= MAV_MODE_FLAG_STABILIZE_ENABLED
            return base
        base |= MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        A = mf.ArduCopterMode
        if self.custom_mode in (A.AUTO, A.GUIDED, A.LOITER, A.RTL, A.CIRCLE, A.POSHOLD, A.BRAKE):
            base |= MAV_MODE_FLAG_GUIDED_ENABLED
        return base

    def _heartbeat(self) -> Any:
        base = self.base_mode()
        status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        ap = mav.MAV_AUTOPILOT_PX4 if self.px4 else mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        return self.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode,
                                         status)

    def _autopilot_version(self) -> Any:
        caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255 if self.px4 else (4 << 24) | (5 << 16)
        return self.mav.autopilot_version_encode(
            caps, version, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, 0x7D4C3A1F)

    def _home_position(self) -> Any:
        c = self.config
        return self.mav.home_position_encode(
            int(c.home_lat_deg * 1e7), int(c.home_lon_deg * 1e7), int(c.home_alt_m * 1000),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6))

    def _sys_status(self) -> Any:
        sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
        return self.mav.sys_status_encode(sensors, sensors, sensors, 200,
                                          int(self.config.battery_voltage * 1000), 500, 80,
                                          0, 0, 0, 0, 0, 0)

    def _extended_sys_state(self) -> Any:
        landed = (mav.MAV_LANDED_STATE_IN_AIR if self.armed and self.p_ned[2] < -0.05
                  else mav.MAV_LANDED_STATE_ON_GROUND)
        return self.mav.extended_sys_state_encode(mav.MAV_VTOL_STATE_MC, landed)

    def _attitude(self) -> Any:
        roll, pitch, yaw = mf.R_to_euler_zyx(self.R_ned_frd)
        w = self.omega_frd
        return self.mav.attitude_encode(self.time_boot_ms(), roll, pitch, yaw, w[0], w[1], w[2])

    def _attitude_quaternion(self) -> Any:
        q = mf.R_to_quat_wxyz(self.R_ned_frd)
        w = self.omega_frd
        return self.mav.attitude_quaternion_encode(self.time_boot_ms(), *q, w[0], w[1], w[2],
                                                   [0.0, 0.0, 0.0, 0.0])

    def _local_position_ned(self) -> Any:
        p, v = self.p_ned, self.v_ned
        return self.mav.local_position_ned_encode(self.time_boot_ms(), *p, *v)

    def _global_position_int(self) -> Any:
        c = self.config
        lat = c.home_lat_deg + math.degrees(self.p_ned[0] / 6378137.0)
        lon = c.home_lon_deg + math.degrees(
            self.p_ned[1] / (6378137.0 * math.cos(math.radians(c.home_lat_deg))))
        hdg = int(math.degrees(self.yaw) % 360.0 * 100)
        return self.mav.global_position_int_encode(
            self.time_boot_ms(), int(lat * 1e7), int(lon * 1e7),
            int((c.home_alt_m - self.p_ned[2]) * 1000), int(-self.p_ned[2] * 1000),
            int(self.v_ned[0] * 100), int(self.v_ned[1] * 100), int(self.v_ned[2] * 100), hdg)
