"""Our frames <-> MAVLink frames, and the PX4 / ArduPilot mode encodings (pure functions).

Our frames (DESIGN.md): ``world`` has z up, ``uav`` is the body frame FLU (x forward, y left,
z up). MAVLink uses ``LOCAL_NED`` (x north, y east, z down) and body FRD (x forward, y right,
z down). How ``world``'s horizontal axes map to north/east is a convention of the site:

- ``"enu"`` (default): world x is east, y north (ROS REP-103 / MAVROS): ``p_ned = (y, x, -z)``;
  the world of docs/notation.md (Frames).
- ``"flu"``: world x is north, world y is west: ``p_ned = (x, -y, -z)``, a rotation by pi about
  x: for a site whose mocap x points north, so that PX4/ArduPilot fed with
  VISION_POSITION_ESTIMATE have their local x along world x. A deploy says so.

Attitudes: ``R_ned_frd = R_ned_world @ R_world_uav @ R_uav_frd`` with ``R_uav_frd =
diag(1, -1, -1)``. Quaternions in MAVLink are ``(w, x, y, z)``; ours (``tdacm.v1.Quaternion``)
name their parts. Yaw rates: about world z (up) in our messages, about NED/FRD z (down) in
MAVLink, so the sign flips for roll and pitch near zero.

Only the vehicle service (and the autopilot emulator, which stands for the autopilot) use this.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError, ShapeError

Array = NDArray[np.float64]
Convention = Literal["flu", "enu"]

R_UAV_FRD: Array = np.diag([1.0, -1.0, -1.0])
"""FRD axes expressed in FLU (and FLU in FRD: the map is its own inverse)."""

_R_NED_WORLD: dict[str, Array] = {
    "flu": np.diag([1.0, -1.0, -1.0]),
    "enu": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
}

# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK): a set bit = ignore.
TYPEMASK_X_IGNORE = 1
TYPEMASK_Y_IGNORE = 2
TYPEMASK_Z_IGNORE = 4
TYPEMASK_VX_IGNORE = 8
TYPEMASK_VY_IGNORE = 16
TYPEMASK_VZ_IGNORE = 32
TYPEMASK_AX_IGNORE = 64
TYPEMASK_AY_IGNORE = 128
TYPEMASK_AZ_IGNORE = 256
TYPEMASK_FORCE_SET = 512
TYPEMASK_YAW_IGNORE = 1024
TYPEMASK_YAW_RATE_IGNORE = 2048
TYPEMASK_VELOCITY_YAW_RATE = 1479  # use vx, vy, vz and yaw_rate
TYPEMASK_VELOCITY_YAW = 2503  # use vx, vy, vz and yaw

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9


def R_ned_world(convention: Convention = "enu") -> Array:
    """(3, 3) rotation taking ``world`` coordinates to ``LOCAL_NED`` (see module docstring)."""
    try:
        return _R_NED_WORLD[convention].copy()
    except KeyError:
        raise ConfigError(
            f"expected a world convention 'flu' or 'enu', got {convention!r}"
        ) from None


def _vec3(v: object, name: str) -> Array:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ShapeError(f"expected {name} of shape (3,), got {a.shape}")
    return a


def world_to_ned(v_w: object, convention: Convention = "enu") -> Array:
    """A point or vector (3,) in ``world`` -> ``LOCAL_NED`` (same units)."""
    return R_ned_world(convention) @ _vec3(v_w, "v_w")


def ned_to_world(v_ned: object, convention: Convention = "enu") -> Array:
    """A point or vector (3,) in ``LOCAL_NED`` -> ``world``."""
    return R_ned_world(convention).T @ _vec3(v_ned, "v_ned")


def flu_to_frd(v_flu: object) -> Array:
    """A vector (3,) in body FLU (``uav``) -> body FRD (also yaw-aligned FLU -> BODY_NED)."""
    return R_UAV_FRD @ _vec3(v_flu, "v_flu")


def frd_to_flu(v_frd: object) -> Array:
    """A vector (3,) in body FRD -> body FLU."""
    return R_UAV_FRD @ _vec3(v_frd, "v_frd")


def R_ned_frd_from_world(R_w_uav: Array, convention: Convention = "enu") -> Array:
    """Attitude ``R_w_uav`` (3, 3) -> the autopilot's ``R_ned_frd``."""
    R = np.asarray(R_w_uav, dtype=float)
    if R.shape != (3, 3):
        raise ShapeError(f"expected R_w_uav of shape (3, 3), got {R.shape}")
    return R_ned_world(convention) @ R @ R_UAV_FRD


def R_world_uav_from_ned(R_ned_frd: Array, convention: Convention = "enu") -> Array:
    """The autopilot's ``R_ned_frd`` (3, 3) -> our attitude ``R_w_uav``."""
    R = np.asarray(R_ned_frd, dtype=float)
    if R.shape != (3, 3):
        raise ShapeError(f"expected R_ned_frd of shape (3, 3), got {R.shape}")
    return R_ned_world(convention).T @ R @ R_UAV_FRD


def quat_wxyz_to_R(q_wxyz: object) -> Array:
    """Unit quaternion ``(w, x, y, z)`` (MAVLink order, Hamilton) -> (3, 3) rotation matrix."""
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape != (4,):
        raise ShapeError(f"expected a quaternion of shape (4,), got {q.shape}")
    n = float(np.linalg.norm(q))
    if not n > 0.0 or not math.isfinite(n):
        raise ConfigError(f"expected a non-zero finite quaternion, got {q.tolist()}")
    w, x, y, z = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def R_to_quat_wxyz(R: Array) -> Array:
    """(3, 3) rotation -> unit quaternion ``(w, x, y, z)`` with ``w >= 0`` (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ShapeError(f"expected R of shape (3, 3), got {R.shape}")
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = (tr, R[0, 0], R[1, 1], R[2, 2])
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s,
                      (R[0, 2] + R[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s,
                      (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s,
                      (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def euler_zyx_to_R(roll: float, pitch: float, yaw: float) -> Array:
    """MAVLink ATTITUDE angles (rad; intrinsic z-y'-x'', i.e. ``Rz(yaw) Ry(pitch) Rx(roll)``)
    -> ``R_ned_frd``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def R_to_euler_zyx(R: Array) -> tuple[float, float, float]:
    """Inverse of :func:`euler_zyx_to_R`: ``(roll, pitch, yaw)`` rad, pitch in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ShapeError(f"expected R of shape (3, 3), got {R.shape}")
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def yaw_rate_world_to_ned(yaw_rate_w: float) -> float:
    """Yaw rate about world z (up) -> about NED/FRD z (down), rad/s."""
    return -float(yaw_rate_w)


def yaw_rate_ned_to_world(yaw_rate_ned: float) -> float:
    """Yaw rate about NED/FRD z (down) -> about world z (up), rad/s."""
    return -float(yaw_rate_ned)


# --------------------------------------------------------------------------------------------
# Modes
# --------------------------------------------------------------------------------------------

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128


class Px4MainMode(IntEnum):
    """PX4 ``PX4_CUSTOM_MAIN_MODE`` (px4_custom_mode.h)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(IntEnum):
    """PX4 ``PX4_CUSTOM_SUB_MODE_AUTO`` (main mode AUTO)."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT ``custom_mode`` of PX4: ``main << 16 | sub << 24``.

    >>> px4_custom_mode(Px4MainMode.OFFBOARD)
    393216
    """
    if not 0 <= main < 256 or not 0 <= sub < 256:
        raise ConfigError(f"expected PX4 main and sub modes in 0..255, got ({main}, {sub})")
    return (int(main) << 16) | (int(sub) << 24)


def px4_decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """``(main, sub)`` of a PX4 HEARTBEAT ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """Readable PX4 mode, e.g. ``OFFBOARD``, ``POSCTL``, ``AUTO.LOITER``."""
    main, sub = px4_decode_custom_mode(custom_mode)
    try:
        name = Px4MainMode(main).name
    except ValueError:
        return f"PX4_{main}_{sub}"
    if main == Px4MainMode.AUTO:
        try:
            return f"AUTO.{Px4AutoSubMode(sub).name}"
        except ValueError:
            return f"AUTO.{sub}"
    return name


class ArduCopterMode(IntEnum):
    """ArduCopter flight modes (HEARTBEAT ``custom_mode``)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    POSHOLD = 16
    BRAKE = 17


def ardupilot_mode_name(custom_mode: int) -> str:
    """Readable ArduCopter mode, e.g. ``GUIDED``."""
    try:
        return ArduCopterMode(custom_mode).name
    except ValueError:
        return f"ARDU_{custom_mode}"
