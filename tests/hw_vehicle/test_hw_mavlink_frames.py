"""world/FLU <-> NED/FRD conversions, quaternions and mode encodings, checked against scipy's
Rotation (an independent implementation) and against hand-derived cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tdacm.devices import mavlink_frames as mf

EPS = 1e-12
FD_STEP = 1e-7
FD_TOL = 1e-6


@pytest.mark.parametrize("conv", ["flu", "enu"])
def test_world_ned_is_a_proper_rotation_and_round_trips(conv: str) -> None:
    R = mf.R_ned_world(conv)
    assert np.allclose(R @ R.T, np.eye(3), atol=EPS) and np.linalg.det(R) == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = rng.normal(size=3)
        assert np.allclose(mf.ned_to_world(mf.world_to_ned(v, conv), conv), v, atol=EPS)
    up = mf.world_to_ned([0.0, 0.0, 1.0], conv)
    assert np.allclose(up, [0.0, 0.0, -1.0])


def test_known_axes() -> None:
    assert np.allclose(mf.world_to_ned([1.0, 0.0, 0.0], "flu"), [1.0, 0.0, 0.0])  # x north
    assert np.allclose(mf.world_to_ned([0.0, 1.0, 0.0], "flu"), [0.0, -1.0, 0.0])  # y west
    assert np.allclose(mf.world_to_ned([1.0, 0.0, 0.0], "enu"), [0.0, 1.0, 0.0])  # x east
    assert np.allclose(mf.world_to_ned([0.0, 1.0, 0.0], "enu"), [1.0, 0.0, 0.0])  # y north
    assert np.allclose(mf.flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    assert np.allclose(mf.frd_to_flu(mf.flu_to_frd([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="convention"):
        mf.R_ned_world("nwu")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        mf.world_to_ned([1.0, 2.0])


def test_quaternions_match_scipy() -> None:
    rng = np.random.default_rng(2)
    for R_ref in Rotation.random(50, random_state=3):
        q_xyzw = R_ref.as_quat()
        q_wxyz = np.r_[q_xyzw[3], q_xyzw[:3]]
        assert np.allclose(mf.quat_wxyz_to_R(q_wxyz), R_ref.as_matrix(), atol=1e-12)
        q = mf.R_to_quat_wxyz(R_ref.as_matrix())
        assert q[0] >= 0
        assert min(np.linalg.norm(q - q_wxyz), np.linalg.norm(q + q_wxyz)) < 1e-12
    # near the branch points of Shepperd's method
    for axis in np.eye(3):
        R = Rotation.from_rotvec(axis * (math.pi - 1e-9)).as_matrix()
        assert np.allclose(mf.quat_wxyz_to_R(mf.R_to_quat_wxyz(R)), R, atol=1e-9)
    assert rng is not None


def test_euler_zyx_matches_scipy_and_inverts() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        roll, yaw = rng.uniform(-math.pi, math.pi, size=2)
        pitch = rng.uniform(-1.5, 1.5)
        R = mf.euler_zyx_to_R(roll, pitch, yaw)
        ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        assert np.allclose(R, ref, atol=1e-12)
        assert np.allclose(mf.R_to_euler_zyx(R), (roll, pitch, yaw), atol=1e-9)


@pytest.mark.parametrize("conv", ["flu", "enu"])
def test_attitude_round_trip_and_level_hover(conv: str) -> None:
    for R_w_uav in Rotation.random(20, random_state=5).as_matrix():
        R_ned_frd = mf.R_ned_frd_from_world(R_w_uav, conv)
        assert np.allclose(R_ned_frd @ R_ned_frd.T, np.eye(3), atol=1e-12)
        assert np.allclose(mf.R_world_uav_from_ned(R_ned_frd, conv), R_w_uav, atol=1e-12)
    # a level uav: level in NED too (FRD z along NED down)
    level = mf.R_ned_frd_from_world(np.eye(3), conv)
    roll, pitch, _ = mf.R_to_euler_zyx(level)
    assert abs(roll) < EPS and abs(pitch) < EPS


def test_yaw_and_yaw_rate_signs_by_finite_difference() -> None:
    # the uav turns left (counter-clockwise seen from above) at r rad/s about world z
    r, psi0 = 0.7, 0.3
    def yaw_ned(t: float) -> float:
        R_w_uav = Rotation.from_euler("z", psi0 + r * t).as_matrix()
        return mf.R_to_euler_zyx(mf.R_ned_frd_from_world(R_w_uav, "flu"))[2]
    rate_fd = (yaw_ned(FD_STEP) - yaw_ned(-FD_STEP)) / (2 * FD_STEP)
    assert rate_fd == pytest.approx(mf.yaw_rate_world_to_ned(r), abs=FD_TOL)
    assert mf.yaw_rate_ned_to_world(mf.yaw_rate_world_to_ned(r)) == r
    # body velocity "forward" is forward in both body frames
    assert np.allclose(mf.flu_to_frd([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0])


def test_mode_encodings() -> None:
    assert mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD) == 6 << 16
    cm = mf.px4_custom_mode(mf.Px4MainMode.AUTO, mf.Px4AutoSubMode.LOITER)
    assert cm == (4 << 16) | (3 << 24)
    assert mf.px4_decode_custom_mode(cm) == (4, 3)
    assert mf.px4_mode_name(cm) == "AUTO.LOITER"
    assert mf.px4_mode_name(3 << 16) == "POSCTL"
    assert mf.ardupilot_mode_name(4) == "GUIDED"
    bits = (mf.TYPEMASK_X_IGNORE | mf.TYPEMASK_Y_IGNORE | mf.TYPEMASK_Z_IGNORE
            | mf.TYPEMASK_AX_IGNORE | mf.TYPEMASK_AY_IGNORE | mf.TYPEMASK_AZ_IGNORE)
    assert bits | mf.TYPEMASK_YAW_IGNORE == mf.TYPEMASK_VELOCITY_YAW_RATE == 1479
    assert bits | mf.TYPEMASK_YAW_RATE_IGNORE == mf.TYPEMASK_VELOCITY_YAW == 2503
