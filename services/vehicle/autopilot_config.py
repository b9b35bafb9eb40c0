"""The emulated autopilot's settings, its PX4/ArduPilot constants and the setpoint it keeps.

Split from :mod:`services.vehicle.autopilot` (the protocol handling), whose module docstring
describes the rules these constants follow.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field
from pymavlink.dialects.v20 import common as mav

from tdacm.devices import mavlink_frames as mf

Flavor = Literal["px4", "ardupilot"]

PEER_TIMEOUT_S = 10.0
PX4_FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (skip the landed check)
# COM_OBL_RC_ACT -> the mode PX4 falls back to (6 Terminate / 7 Disarm: None, disarm)
PX4_OFFBOARD_LOSS_MODES: dict[int, tuple[str, int | None]] = {
    0: ("Position", mf.px4_custom_mode(mf.Px4MainMode.POSCTL)),
    1: ("Altitude", mf.px4_custom_mode(mf.Px4MainMode.ALTCTL)),
    2: ("Stabilized", mf.px4_custom_mode(mf.Px4MainMode.STABILIZED)),
    3: ("Return", mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.RTL)),
    4: ("Land", mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LAND)),
    5: ("Hold", mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LOITER)),
    6: ("Terminate", None),
    7: ("Disarm", None),
}
# messages that act on the vehicle: counted as refused commands when signing drops them
COMMAND_MSG_IDS = {mav.MAVLINK_MSG_ID_COMMAND_LONG, mav.MAVLINK_MSG_ID_COMMAND_INT,
                   mav.MAVLINK_MSG_ID_SET_MODE, mav.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                   mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, mav.MAVLINK_MSG_ID_PARAM_SET}

PX4_DEFAULT_RATES_HZ = {
    mav.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}


class AutopilotConfig(BaseModel):
    """Settings of one emulated autopilot (loopback only)."""

    model_config = ConfigDict(extra="forbid")
    flavor: Flavor = "px4"
    host: str = "127.0.0.1"
    port: int = Field(0, ge=0, le=65535)
    remote: str = ""  # "127.0.0.1:14540": also send to this address (PX4 SITL style)
    system_id: int = Field(1, ge=1, le=255)
    rate_hz: float = Field(100.0, gt=0, le=1000)  # emulator loop rate
    offboard_loss_timeout_s: float = Field(1.0, ge=0, le=60)  # PX4 COM_OF_LOSS_T
    offboard_loss_action: int = Field(0, ge=0, le=7)  # PX4 COM_OBL_RC_ACT (module docstring)
    guided_velocity_timeout_s: float = Field(3.0, gt=0)  # ArduPilot GUID_TIMEOUT
    signing_key_file: str = ""  # MAVLink 2 signing key (services.vehicle.signing); "" = off
    signing_required: bool = True  # with a key: drop unsigned / badly signed messages
    velocity_time_constant_s: float = Field(0.15, gt=0)
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    battery_voltage: float = 16.2
    initial_altitude_m: float = 0.0  # start hovering at this height (armed) if > 0
    vision_fusion: bool = True  # VISION_POSITION_ESTIMATE sets the position and yaw (EKF2_EV)
    rc_offboard_switch: bool = False  # a pilot holds the RC offboard switch: PX4 enters
    # OFFBOARD (ArduPilot GUIDED) by itself whenever the setpoint stream qualifies


@dataclass
class Setpoint:
    """A received SET_POSITION_TARGET_LOCAL_NED (velocity + yaw rate part), LOCAL_NED."""

    frame: int
    type_mask: int
    velocity: tuple[float, float, float]
    yaw: float
    yaw_rate: float
    received: float
