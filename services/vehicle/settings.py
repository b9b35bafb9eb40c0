"""Settings of the vehicle service (:mod:`services.vehicle.service`, which re-exports them)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from services.runtime import ServiceSettings
from tdacm import safety as sf


class VehicleSettings(ServiceSettings):
    """Settings of the vehicle service (``tdacm run vehicle --set key=value``)."""

    url: str = Field("udpout:127.0.0.1:14540", description="pymavlink connection string: "
                     "udpout:HOST:PORT, udpin:HOST:PORT, /dev/ttyACM0 (serial)")
    baud: int = Field(921600, gt=0, description="serial links only")
    flavor: Literal["px4", "ardupilot"] = "px4"
    target_system: int = Field(1, ge=1, le=255)
    target_component: int = Field(1, ge=0, le=255)
    source_system: int = Field(1, ge=1, le=255, description="ours: same system, component 191")
    world_convention: Literal["flu", "enu"] = Field(
        "enu", description="world <-> NED: enu (REP-103, world x east) or flu (world x north, "
        "y west); tdacm.devices.mavlink_frames")
    setpoint_rate_hz: float = Field(30.0, ge=20.0, le=200.0)
    state_rate_hz: float = Field(50.0, gt=0, le=500)
    telemetry_rate_hz: float = Field(50.0, gt=0, le=500, description="asked of the autopilot")
    cmd_timeout_s: float = Field(0.3, gt=0)
    failsafe_after_s: float = Field(2.0, ge=0, description="of stale vehicle/cmd, after hold")
    failsafe: Literal["hold", "position", "land"] = "position"
    link_timeout_s: float = Field(3.0, gt=0)
    command_timeout_s: float = Field(0.5, gt=0)
    command_retries: int = Field(3, ge=0)
    offboard_min_stream_s: float = Field(1.2, ge=0)
    offboard_retry_s: float = Field(5.0, ge=0)
    max_speed: float = Field(2.0, gt=0, description="m/s, per axis")
    retreat_speed: float = Field(0.05, ge=0, description="m/s along safety/state retreat_direction")
    max_yaw_rate: float = Field(1.0, gt=0, description="rad/s")
    mocap_object: str = Field("", description="child_frame_id in mocap/pose to forward")
    signing_key_file: str = Field("", description="MAVLink 2 signing key file (tdacm mavlink-key"
                                  "); empty: an unsigned link (logged as a warning)")
    signing_required: bool = Field(True, description="with a key: drop unsigned or badly signed "
                                   "messages from the autopilot")
    check_autopilot_params: bool = Field(True, description="read the offboard-loss parameters "
                                         "at start-up; refuse ARM/OFFBOARD unless in range")
    offboard_loss_timeout_range_s: tuple[float, float] = Field(
        (0.1, 1.0), description="allowed PX4 COM_OF_LOSS_T / ArduPilot GUID_TIMEOUT, s")
    offboard_loss_actions: list[int] = Field(
        [0, 4, 5], description="allowed PX4 COM_OBL_RC_ACT (0 Position, 4 Land, 5 Hold)")
    safety_deadline_s: float = Field(sf.SAFETY_DEADLINE_S, gt=0, description="s: a "
                                     "safety/state older than this (or none yet) holds")
