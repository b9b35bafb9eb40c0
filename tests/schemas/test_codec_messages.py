"""schemas.codec for the messages the services used to read and build by hand: the reference,
line features, the controller's status, the arm command and the camera matrix. Each round-trips
through the bytes bit-exactly, and each layout is checked against the wire's own named fields
(read here directly, not through the codec)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from google.protobuf.message import Message
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from schemas import arm_pb2, codec, controller_pb2, vision_pb2
from tdacm.control.events import ReferenceEvent
from tdacm.errors import DecodeError, ShapeError

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
STAMP = st.integers(min_value=0, max_value=2**62)


def _wire(m: Message) -> Message:
    out = type(m)()
    out.ParseFromString(m.SerializeToString())
    return out


@given(STAMP, st.integers(0, 6).flatmap(lambda n: st.tuples(
    arrays(np.float64, (2 * n,), elements=FINITE), arrays(np.float64, (2 * n,), elements=FINITE))),
    FINITE, FINITE, arrays(np.float64, (4,), elements=FINITE))
def test_reference_round_trips_into_its_fields(t_ns: int, sds: tuple[np.ndarray, np.ndarray],
                                               f: float, fd: float, plane: np.ndarray) -> None:
    s_d, s_d_dot = sds
    m = _wire(codec.reference(t_ns, s_d, s_d_dot, f, fd, plane))
    assert isinstance(m, controller_pb2.Reference)
    # the wire's fields, read directly: the flat [theta_1, rho_1, ...] and one id per pair
    assert list(m.s_d) == s_d.tolist() and list(m.s_d_dot) == s_d_dot.tolist()
    assert list(m.line_ids) == list(range(len(s_d) // 2)) and list(m.plane) == plane.tolist()
    assert (m.header.stamp_ns, m.header.frame_id, m.f_dn, m.f_dn_dot) == (t_ns, "camera", f, fd)
    r = codec.decode_reference(m)
    assert r.s_d.tobytes() == s_d.tobytes() and r.s_d_dot.tobytes() == s_d_dot.tobytes()
    assert (r.stamp_ns, r.f_dn, r.f_dn_dot, r.plane_w) == (t_ns, f, fd, tuple(plane.tolist()))
    assert r.ids == codec.reference_line_ids(r) == tuple(range(len(s_d) // 2))
    assert isinstance(r, ReferenceEvent)  # the core's own event: the controller feeds it as is


def test_reference_ids_shapes_and_nonfinite_values() -> None:
    m = codec.reference(5, [0.1, 0.2, 0.3, 0.4], [0.0] * 4, 2.5, 0.0, ids=[7, 3])
    assert list(m.line_ids) == [7, 3] and codec.reference_line_ids(codec.decode_reference(m)) == (7, 3)
    m.ClearField("line_ids")
    m.line_ids.append(1)  # one id for two pairs: the ids are not used
    assert codec.reference_line_ids(codec.decode_reference(m)) is None
    for bad in ([0.1], [0.1, 0.2, 0.3]):
        with pytest.raises(ShapeError, match="reference: expected s_d of"):
            codec.reference(0, bad, bad, 1.0, 0.0)
    with pytest.raises(ShapeError, match="reference"):
        codec.reference(0, [0.1, 0.2], [0.0], 1.0, 0.0)
    assert len(codec.reference(0, [0.1, 0.2], [], 1.0, 0.0).s_d_dot) == 0  # rates not given
    with pytest.raises(ShapeError, match="plane"):
        codec.reference(0, [0.1, 0.2], [0.0, 0.0], 1.0, 0.0, plane=[0.0, 1.0])
    m = codec.reference(0, [0.1, math.nan], [0.0, 0.0], 1.0, 0.0)
    with pytest.raises(DecodeError, match=r"Reference\.s_d"):
        codec.decode_reference(m)
    assert math.isnan(codec.decode_reference(m, finite=False).s_d[1])
    m = codec.reference(0, [0.1, 0.2], [0.0, 0.0], math.inf, 0.0)
    with pytest.raises(DecodeError, match="f_dn"):
        codec.decode_reference(m)


@given(STAMP, st.lists(st.tuples(st.integers(0, 99), FINITE, FINITE, FINITE, FINITE, FINITE,
                                 FINITE, st.floats(0, 1)), max_size=6))
def test_line_features_round_trip_into_their_fields(t_ns: int, rows: list[tuple]) -> None:
    ids = [r[0] for r in rows]
    s = np.array([r[1:3] for r in rows], dtype=float).reshape(-1, 2)
    segs = np.array([r[3:7] for r in rows], dtype=float).reshape(-1, 2, 2)
    scores = np.array([r[7] for r in rows], dtype=float)
    m = _wire(codec.line_features(t_ns, ids, s, segs, scores, n_reference=4, backend="lsd",
                                  source_seq=9, latency_ns=11))
    assert isinstance(m, vision_pb2.LineFeatures)
    assert (m.header.stamp_ns, m.header.frame_id, m.n_reference, m.backend, m.source_seq,
            m.latency_ns) == (t_ns, "camera", 4, "lsd", 9, 11)
    # independently: line k's fields, the segment (x1, y1) = segs[k, 0], (x2, y2) = segs[k, 1]
    for k, ln in enumerate(m.lines):
        assert (ln.id, ln.theta, ln.rho, ln.score) == (ids[k], s[k, 0], s[k, 1], scores[k])
        assert (ln.segment.x1, ln.segment.y1, ln.segment.x2, ln.segment.y2) == tuple(
            segs[k].reshape(-1).tolist())
    ls = codec.decode_lines(m)
    assert ls.ids == tuple(ids) and ls.n_reference == 4 and ls.stamp_ns == t_ns
    for got, want in ((ls.s, s), (ls.segments_px, segs), (ls.scores, scores)):
        assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_line_features_refuse_rows_that_do_not_agree() -> None:
    with pytest.raises(ShapeError, match="got 2, 1, 1, 1"):
        codec.line_features(0, [0, 1], [[0.1, 0.2]], np.zeros((1, 2, 2)), [1.0])


def test_controller_status_round_trips_its_vectors_and_scalars() -> None:
    e_s, dsh, qdd = np.array([0.1, -0.2, 3e-9, 4.0]), np.array([1e-3, 2e-3, 0.0, -1.0]), \
        np.array([0.1, 0.0, -0.05, 0.01, 0.3])
    m = _wire(codec.controller_status(42, e_s, dsh, qdd, mode="contact", law="proposed",
                                      f_n=2.5, compute_ns=1234, lines_seq=3, vision_held=True))
    assert isinstance(m, controller_pb2.ControllerStatus)
    assert list(m.e_s) == e_s.tolist() and list(m.q_dot_des) == qdd.tolist()
    assert (m.header.stamp_ns, m.header.frame_id, m.mode, m.law, m.f_n, m.compute_ns,
            m.lines_seq, m.vision_held) == (42, "camera", "contact", "proposed", 2.5, 1234, 3, True)
    v = codec.decode_status_vectors(m)
    assert v.stamp_ns == 42
    for got, want in ((v.e_s, e_s), (v.delta_s_hat, dsh), (v.q_dot_des, qdd)):
        assert got.tobytes() == want.tobytes()
    m.e_s.append(math.nan)
    with pytest.raises(DecodeError, match=r"ControllerStatus\.e_s"):
        codec.decode_status_vectors(m)


def test_arm_command_decodes_its_mode_and_values() -> None:
    m = _wire(codec.arm_command(1, arm_pb2.ArmCommand.STRAIN_RATE, [0.5, -0.25]))
    mode, values = codec.decode_arm_command(m)
    assert mode == arm_pb2.ArmCommand.STRAIN_RATE and values.tolist() == list(m.values)


def test_camera_matrix_is_row_major_as_sent() -> None:
    m = CameraCalibration(K=[500.0, 0.5, 320.0, 0.0, 501.0, 240.0, 0.0, 0.0, 1.0], width=640,
                          height=480)
    K = codec.decode_camera_matrix(_wire(m))
    # row-major (ROS CameraInfo and Foxglove): K[0, 2] = cx is the third value, K[1, 1] = fy
    assert (K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2], K[2, 2]) == (500.0, 0.5, 320.0, 501.0,
                                                                        240.0, 1.0)
    with pytest.raises(ShapeError, match="expected 9 values, got 4"):
        codec.decode_camera_matrix(CameraCalibration(K=[1.0, 0.0, 0.0, 1.0]))


def test_a_repeated_double_field_reads_as_sent_or_names_a_nonfinite_value() -> None:
    m = _wire(codec.arm_state(3, [0.1, -2e-7], [0.0, 1.5], [0.01], [0.0], [4.0]))
    q = codec.decode_doubles(m, "q")
    assert q.dtype == np.float64 and q.tolist() == list(m.q) == [0.1, -2e-7]
    assert codec.decode_doubles(arm_pb2.ArmCommand(), "values").shape == (0,)
    m.tendon_tension.append(math.inf)
    with pytest.raises(DecodeError, match=r"ArmState\.tendon_tension: \[4\.0, inf\]"):
        codec.decode_doubles(m, "tendon_tension")
    assert codec.decode_doubles(m, "tendon_tension", finite=False)[1] == math.inf
