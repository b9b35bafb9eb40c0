"""Property tests: every decoder and device parser, fed random, truncated and bit-flipped bytes,
either returns a value or raises its documented exception; nothing else escapes.

Documented exceptions: :class:`tdacm.errors.DecodeError` for ``services.runtime.bus.decode``,
RDT, Vicon and CAN Simple; ``ValueError`` for the socketcand ``send`` parser (the hub answers
``< error >``); ``pymavlink`` ``MAVError`` for MAVLink (the vehicle service catches it; with
``robust_parsing`` as ``mavutil`` sets it, bad bytes come back as ``BAD_DATA`` messages).
The long-running counterpart is ``fuzz/`` (atheris).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
from google.protobuf.message import Message
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from schemas import force_pb2, safety_pb2, vehicle_pb2, vision_pb2
from schemas.registry import HEALTH_TYPE, TOPIC_TYPES
from services.runtime.bus import ENCODING_PREFIX, decode, nonfinite_field
from services.tendons import hub
from services.tendons.odrive_can import CanSimple
from tdacm.devices import netft_cal, rdt, vicon
from tdacm.errors import DecodeError

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TYPES: list[type[Message]] = [*dict.fromkeys([*TOPIC_TYPES.values(), HEALTH_TYPE])]
CAN = CanSimple()


def mutations(valid: bytes) -> st.SearchStrategy[bytes]:
    """Truncations, bit flips, splices and random bytes around a valid encoding."""
    n = max(len(valid), 1)
    trunc = st.integers(0, n).map(lambda k: valid[:k])
    flips = st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 7)), min_size=1,
                     max_size=8).map(lambda fl: _flip(valid, fl))
    splice = st.tuples(st.integers(0, n), st.binary(max_size=32)).map(
        lambda t: valid[:t[0]] + t[1] + valid[t[0]:])
    return st.one_of(trunc, flips, splice, st.binary(max_size=4 * n + 16))


def _flip(b: bytes, flips: list[tuple[int, int]]) -> bytes:
    if not b:
        return b
    a = bytearray(b)
    for i, bit in flips:
        a[i % len(a)] ^= 1 << bit
    return bytes(a)


def sample_message(t: type[Message]) -> bytes:
    """A populated message of type ``t`` (headers, nested, repeated, NaN-free)."""
    m = t()
    if "header" in t.DESCRIPTOR.fields_by_name:
        m.header.stamp_ns, m.header.seq, m.header.frame_id = 123456789, 42, "ft"
    if isinstance(m, force_pb2.WrenchStamped):
        m.wrench.linear.z, m.status = -3.5, 7
    elif isinstance(m, vision_pb2.LineFeatures):
        for i in range(3):
            ln = m.lines.add()
            ln.theta, ln.rho = 0.1 * i, -0.2 * i
    elif isinstance(m, vehicle_pb2.VehicleState):
        m.pose.position.x, m.mode, m.link_ok = 1.5, "OFFBOARD", True
    elif isinstance(m, safety_pb2.SafetyState):
        m.level, m.reasons[:] = 2, ["stale force/wrench"]
    return m.SerializeToString()


# --------------------------------------------------------------------------------- runtime decode
@FUZZ
@given(data=st.data(), i=st.integers(0, len(TYPES) - 1))
def test_runtime_decode_only_raises_decode_error(data: st.DataObject, i: int) -> None:
    t = TYPES[i]
    payload = data.draw(mutations(sample_message(t)))
    enc = ENCODING_PREFIX + t.DESCRIPTOR.full_name
    try:
        msg = decode(t, payload, enc)
    except DecodeError:
        return
    assert isinstance(msg, t)
    bad = nonfinite_field(msg)  # the runtime's NaN scan must survive any decoded value too
    assert bad is None or isinstance(bad, str)


@FUZZ
@given(payload=st.binary(max_size=64), enc=st.text(max_size=60), i=st.integers(0, len(TYPES) - 1))
def test_runtime_decode_wrong_encoding_is_decode_error(payload: bytes, enc: str, i: int) -> None:
    t = TYPES[i]
    if enc == ENCODING_PREFIX + t.DESCRIPTOR.full_name:
        return
    try:
        decode(t, payload, enc)
    except DecodeError as e:
        assert t.DESCRIPTOR.full_name in str(e)
    else:
        raise AssertionError("a wrong encoding was accepted")


def test_runtime_decode_nan_is_found_not_raised() -> None:
    m = force_pb2.WrenchStamped()
    m.wrench.linear.y = math.nan
    got = decode(force_pb2.WrenchStamped, m.SerializeToString(),
                 ENCODING_PREFIX + "tdacm.v1.WrenchStamped")
    assert nonfinite_field(got) == "wrench.linear.y"


# --------------------------------------------------------------------------------- ATI RDT
RDT_RECORD = rdt.pack_record(rdt.RdtRecord(5, 77, 0, (1, -2, 3, -4, 5, -6)))
CAL = netft_cal.Calibration(1_000_000, 1_000, "N", "N-mm")


@FUZZ
@given(payload=st.one_of(mutations(RDT_RECORD), mutations(RDT_RECORD * 3)))
def test_rdt_records(payload: bytes) -> None:
    try:
        recs = rdt.unpack_records(payload)
    except DecodeError:
        assert len(payload) % 36 or not payload
        return
    assert len(recs) == len(payload) // 36
    for r in recs:
        F = netft_cal.counts_to_wrench(CAL, r.counts)
        assert F.shape == (6,) and np.all(np.isfinite(F))
        rdt.classify_status(r.status)
        rdt.decode_status(r.status)
        rdt.sequence_step(1, r.rdt_sequence)


@FUZZ
@given(payload=st.one_of(mutations(rdt.pack_request(rdt.RdtCommand.START_REALTIME)),
                         mutations(netft_cal.pack_calinfo_response(CAL))))
def test_rdt_request_and_calinfo(payload: bytes) -> None:
    for fn in (rdt.unpack_request, netft_cal.unpack_calinfo_response):
        with contextlib.suppress(DecodeError):
            fn(payload)


XML = netft_cal.build_netftapi2(netft_cal.NetFTConfig("Nano25", CAL, 7000, 1, 0, "FT1")).encode()


@FUZZ
@given(payload=st.one_of(mutations(XML), st.text(max_size=200).map(str.encode)))
def test_netftapi2_xml(payload: bytes) -> None:
    if b"encoding" in payload:
        return  # a declared codec escapes as ValueError/LookupError: test_fuzz_regressions.py
    try:
        cfg = netft_cal.parse_netftapi2(payload)
    except DecodeError:
        return
    assert cfg.calibration.counts_per_force > 0


# --------------------------------------------------------------------------------- Vicon
VICON = vicon.pack_frame(vicon.ViconFrame(9, (vicon.ViconObject("acm1", (1.0, 2.0, 3.0),
                                                                (0.1, 0.2, 0.3)),
                                               vicon.ViconObject("wall", (0.0, 0.0, 0.0),
                                                                 (0.0, 0.0, 1.0)))))


@FUZZ
@given(payload=mutations(VICON))
def test_vicon_frames(payload: bytes) -> None:
    try:
        frame = vicon.unpack_frame(payload)
    except DecodeError:
        return
    for obj in frame.objects:
        T = vicon.object_to_T(obj)
        assert T.shape == (4, 4)


# --------------------------------------------------------------------------------- CAN Simple
CAN_IDS = sorted({m.frame_id for m in CAN.db.messages})


@FUZZ
@given(can_id=st.one_of(st.sampled_from(CAN_IDS), st.integers(0, 0x1FFFFFFF)),
       data=st.binary(max_size=12))
def test_odrive_can_decode(can_id: int, data: bytes) -> None:
    try:
        node, name, signals = CAN.decode(can_id, data)
    except DecodeError:
        return
    assert 0 <= node < 64 and isinstance(name, str) and isinstance(signals, dict)


@FUZZ
@given(body=st.one_of(st.text(max_size=60),
                      st.lists(st.sampled_from(["send", "0x1", "12", "8", "ff", "zz", "-1",
                                                "00", "7FF", "100000000"]),
                               max_size=12).map(" ".join)))
def test_socketcand_send_parser(body: str) -> None:
    try:
        f = hub.parse_send(body)
    except ValueError:
        return
    assert 0 <= len(f.data) <= 8


# --------------------------------------------------------------------------------- MAVLink
def _mav_bytes() -> bytes:
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 0),
            enc.local_position_ned_encode(1000, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3),
            enc.attitude_quaternion_encode(1000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            enc.command_ack_encode(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)]
    return b"".join(m.pack(enc) for m in msgs)


MAV = _mav_bytes()


@FUZZ
@given(payload=mutations(MAV))
def test_mavlink_parse_as_mavutil_does(payload: bytes) -> None:
    parser = mav.MAVLink(None)
    parser.robust_parsing = True  # as pymavlink.mavutil sets it for every connection
    try:
        msgs = parser.parse_buffer(payload) or []
    except mav.MAVError:
        return
    for m in msgs:
        m.get_type()
        m.to_dict()
