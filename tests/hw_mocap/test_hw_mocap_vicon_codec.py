"""Vicon UDP Object Stream codec and rotations, against bytes built by hand and scipy."""

from __future__ import annotations

import contextlib
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tdacm.devices import vicon
from tdacm.errors import DecodeError

TOL_R = 1e-12
ANGLE = st.floats(-3.0, 3.0)


def test_one_object_packet_is_80_bytes_laid_out_as_documented() -> None:
    obj = vicon.ViconObject("acm1_uav", (1000.5, -2.0, 3.0), (0.1, -0.2, 0.3))
    raw = vicon.pack_frame(vicon.ViconFrame(42, (obj,)))
    by_hand = ((42).to_bytes(4, "little") + bytes([1]) + bytes([0]) + (72).to_bytes(2, "little")
               + b"acm1_uav".ljust(24, b"\0")
               + b"".join(struct.pack("<d", v) for v in (1000.5, -2.0, 3.0, 0.1, -0.2, 0.3)))
    assert raw == by_hand and len(raw) == 80
    assert vicon.unpack_frame(raw) == vicon.ViconFrame(42, (obj,))


def test_many_objects_split_into_packets_with_one_frame_number() -> None:
    objs = tuple(vicon.ViconObject(f"o{i}", (i, 0, 0), (0, 0, 0)) for i in range(30))
    pkts = list(vicon.pack_frames(vicon.ViconFrame(7, objs), max_bytes=1024))
    assert [len(p) <= 1024 for p in pkts] == [True] * 3
    frames = [vicon.unpack_frame(p) for p in pkts]
    assert {f.frame_number for f in frames} == {7}
    assert sum((f.objects for f in frames), ()) == objs


def test_unknown_items_are_skipped_by_their_size() -> None:
    obj = vicon.ViconObject("a", (1, 2, 3), (0, 0, 0))
    item = vicon.pack_frame(vicon.ViconFrame(1, (obj,)))[5:]
    raw = struct.pack("<IB", 1, 2) + bytes([9]) + (4).to_bytes(2, "little") + b"xxxx" + item
    assert vicon.unpack_frame(raw).objects == (obj,)


@pytest.mark.parametrize("cut", [0, 3, 5, 7, 20, 79])
def test_truncated_packets_raise_decode_error(cut: int) -> None:
    raw = vicon.pack_frame(vicon.ViconFrame(1, (vicon.ViconObject("a", (1, 2, 3), (0, 0, 0)),)))
    with pytest.raises(DecodeError):
        vicon.unpack_frame(raw[:cut])


@given(st.binary(max_size=300))
def test_any_bytes_decode_or_raise_decode_error(data: bytes) -> None:
    with contextlib.suppress(DecodeError):
        vicon.unpack_frame(data)


@given(ANGLE, st.floats(-1.5, 1.5), ANGLE)
def test_euler_conventions_match_scipy_and_invert(rx: float, ry: float, rz: float) -> None:
    r = (rx, ry, rz)
    Ri = vicon.euler_xyz_to_R(r, vicon.EulerOrder.XYZ_INTRINSIC)
    Re = vicon.euler_xyz_to_R(r, vicon.EulerOrder.XYZ_EXTRINSIC)
    np.testing.assert_allclose(Ri, Rotation.from_euler("XYZ", r).as_matrix(), atol=TOL_R)
    np.testing.assert_allclose(Re, Rotation.from_euler("xyz", r).as_matrix(), atol=TOL_R)
    for order, R in ((vicon.EulerOrder.XYZ_INTRINSIC, Ri), (vicon.EulerOrder.XYZ_EXTRINSIC, Re)):
        np.testing.assert_allclose(vicon.euler_xyz_to_R(vicon.R_to_euler_xyz(R, order), order), R,
                                   atol=1e-9)


def test_quaternions_match_scipy_including_near_pi() -> None:
    rng = np.random.default_rng(5)
    mats = list(Rotation.random(50, random_state=7).as_matrix())
    mats += [Rotation.from_rotvec(np.pi * np.array(a) / np.linalg.norm(a)).as_matrix()
             for a in rng.normal(size=(5, 3))]
    for R in mats:
        q = vicon.R_to_quat(R)
        ref = Rotation.from_matrix(R).as_quat()
        ref = -ref if ref[3] < 0 else ref
        assert abs(abs(q @ ref) - 1.0) < 1e-9
        np.testing.assert_allclose(vicon.quat_to_R(q), R, atol=1e-9)
    with pytest.raises(DecodeError):
        vicon.quat_to_R((0, 0, 0, 0))


def test_object_pose_to_world_in_si() -> None:
    obj = vicon.ViconObject("uav", (1000.0, 2000.0, 500.0), (0.0, 0.0, np.pi / 2))
    T_world_vicon = np.eye(4)
    T_world_vicon[:3, 3] = (0.1, 0.0, 0.0)
    T_obj_body = np.eye(4)
    T_obj_body[:3, 3] = (0.0, 0.0, -0.05)            # body origin 5 cm below the marker origin
    T = vicon.vicon_to_world(T_world_vicon, vicon.object_to_T(obj), T_obj_body)
    np.testing.assert_allclose(T[:3, 3], (1.1, 2.0, 0.45), atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], (0.0, 1.0, 0.0), atol=1e-12)   # x rotated onto world y
    back = vicon.T_to_object("uav", vicon.object_to_T(obj))
    np.testing.assert_allclose(back.translation_mm, obj.translation_mm, atol=1e-9)
    np.testing.assert_allclose(back.rotation_rad, obj.rotation_rad, atol=1e-12)
