"""The client-publish gate on its own (every refusal reason, the rate rule's safe exception), and
the shipped Test 1 layout: each panel placed, each topic and message path one the bridge serves,
each Publish button a message the gate accepts."""

from __future__ import annotations

import json

import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from google.protobuf.descriptor import FieldDescriptor

from schemas import safety_pb2
from schemas.registry import TOPIC_TYPES
from services.foxglove import layout, overlay
from services.foxglove.client_publish import ALLOWED, MAX_PAYLOAD_BYTES, Accepted, ClientGate, Refused

Op = safety_pb2.OperatorCommand
RATE_HZ = 2.0
PENDING = {"tf/frames"}  # the transform tree (issue 20, item 4): in the layout before the bus
NUMERIC = {
    FieldDescriptor.TYPE_DOUBLE,
    FieldDescriptor.TYPE_FLOAT,
    FieldDescriptor.TYPE_INT64,
    FieldDescriptor.TYPE_UINT32,
    FieldDescriptor.TYPE_UINT64,
    FieldDescriptor.TYPE_INT32,
}


def _gate() -> ClientGate:
    g = ClientGate(True, RATE_HZ)
    assert g.advertise(1, 1, "/safety/estop", "protobuf", "tdacm.v1.EStop") is None
    assert g.advertise(1, 2, "operator/cmd", "json", "tdacm.v1.OperatorCommand") is None
    return g


def _reason(got: Accepted | Refused | None) -> str:
    return got.reason if isinstance(got, Refused) else "accepted" if got else "none"


def test_gate_refuses_each_bad_message_with_its_reason() -> None:
    g = _gate()
    estop = safety_pb2.EStop(engaged=True).SerializeToString()
    bad_enum = Op(action=99).SerializeToString()  # type: ignore[arg-type]  # open enum: on the wire
    extra = estop + bytes([15 << 3, 1])  # field 15 (varint 1): not in tdacm.v1.EStop
    cases = {
        "topic": g.advertise(1, 3, "vehicle/cmd", "protobuf", "tdacm.v1.VehicleCommand"),
        "schema": g.advertise(1, 4, "safety/estop", "json", "tdacm.v1.OperatorCommand"),
        "encoding": g.advertise(1, 5, "safety/estop", "cbor", "tdacm.v1.EStop"),
    }
    assert {k: v.reason for k, v in cases.items() if v} == {k: k for k in cases}
    assert _reason(g.message(1, 3, estop, 0.0)) == "topic"  # its messages too
    assert _reason(g.message(1, 9, estop, 0.0)) == "unknown_channel"
    assert _reason(g.message(1, 1, b"\xff" * (MAX_PAYLOAD_BYTES + 1), 0.0)) == "oversized"
    assert _reason(g.message(1, 1, b"\x0a\xff", 0.0)) == "malformed"
    assert _reason(g.message(1, 1, extra, 0.0)) == "invalid"
    assert _reason(g.message(1, 2, b'{"action": 99}', 0.0)) == "invalid"
    assert (
        _reason(g.message(1, 2, json.dumps({"action": "START", "source": "s" * 300}).encode(), 0.0))
        == "invalid"
    )
    g.advertise(1, 6, "operator/cmd", "protobuf", "tdacm.v1.OperatorCommand")
    assert _reason(g.message(1, 6, bad_enum, 0.0)) == "invalid"
    assert _reason(g.message(1, 6, Op(action=Op.NONE).SerializeToString(), 0.0)) == "invalid"
    off = ClientGate(False, RATE_HZ)
    assert _reason(off.advertise(1, 1, "safety/estop", "protobuf", "tdacm.v1.EStop")) == "disabled"
    assert _reason(off.message(1, 1, estop, 0.0)) == "disabled"


def test_gate_rate_limits_all_but_what_only_stops_motion() -> None:
    g = _gate()
    release = safety_pb2.EStop(engaged=False).SerializeToString()
    engage = safety_pb2.EStop(engaged=True).SerializeToString()
    period = 1.0 / RATE_HZ
    assert [
        _reason(g.message(1, 1, m, t))
        for m, t in [
            (release, 0.0),
            (release, 0.1),
            (engage, 0.15),
            (engage, 0.2),
            (release, 0.2 + period + 0.01),
        ]
    ] == ["accepted", "rate", "accepted", "accepted", "accepted"]
    stop, start = b'{"action": "STOP"}', b'{"action": "START"}'
    assert [
        _reason(g.message(1, 2, m, 10.0 + i * 0.01)) for i, m in enumerate([start, start, stop, stop])
    ] == ["accepted", "rate", "accepted", "accepted"]
    got = g.message(1, 2, b'{"action": "RESET_SAFETY", "acknowledgeGone": ["vision"]}', 20.0)
    assert isinstance(got, Accepted) and got.topic == "operator/cmd"
    assert got.msg.action == Op.RESET_SAFETY and list(got.msg.acknowledge_gone) == ["vision"]  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def shipped() -> dict:
    return layout.load()


def _panels_of(shipped: dict, kind: str) -> dict[str, dict]:
    return {k: v for k, v in shipped["configById"].items() if k.split("!")[0] == kind}


def test_layout_places_every_panel_of_the_test1_view(shipped: dict) -> None:
    placed = layout.panels(shipped)
    assert sorted(placed) == sorted(shipped["configById"]) and len(set(placed)) == len(placed)
    kinds = {p.split("!")[0] for p in placed}
    assert {"Image", "Plot", "3D", "Publish"} <= kinds


def test_layout_names_only_topics_the_bridge_serves(shipped: dict) -> None:
    served = set(TOPIC_TYPES) | {overlay.TOPIC}
    named = set().union(*layout.topics(shipped).values())
    assert named - served <= PENDING, named - served - PENDING
    (image,) = _panels_of(shipped, "Image").values()
    mode = image["imageMode"]
    assert TOPIC_TYPES[mode["imageTopic"]] is CompressedImage
    assert TOPIC_TYPES[mode["calibrationTopic"]] is CameraCalibration
    assert set(mode["annotations"]) == {overlay.TOPIC}


def test_layout_plot_paths_are_numeric_fields_of_their_topic(shipped: dict) -> None:
    paths = [p["value"] for cfg in _panels_of(shipped, "Plot").values() for p in cfg["paths"]]
    assert {"controller/status.f_n", "controller/reference.f_dn"} <= set(paths)
    for path in paths:
        topic, *fields = path.split(".")
        desc = TOPIC_TYPES[topic].DESCRIPTOR
        for i, name in enumerate(fields):
            f = desc.fields_by_name.get(name)
            assert f is not None, f"{path}: no field {name} in {desc.full_name}"
            if i < len(fields) - 1:
                desc = f.message_type
        assert f.type in NUMERIC, path


def test_layout_publish_buttons_send_what_the_gate_accepts(shipped: dict) -> None:
    buttons = _panels_of(shipped, "Publish")
    g = ClientGate(True, RATE_HZ)
    sent: dict[str, object] = {}
    for i, (pid, cfg) in enumerate(sorted(buttons.items())):
        topic = cfg["topicName"]
        assert cfg["datatype"] == ALLOWED[topic].DESCRIPTOR.full_name, pid
        assert g.advertise(7, i, topic, "json", cfg["datatype"]) is None
        got = g.message(7, i, cfg["value"].encode(), 100.0 * i)
        assert isinstance(got, Accepted), (pid, got)
        sent[cfg["buttonText"]] = got.msg
    assert sent["E-STOP"] == safety_pb2.EStop(engaged=True, reason="foxglove panel")
    assert sent["Release e-stop"] == safety_pb2.EStop(engaged=False, reason="foxglove panel")
    assert sent["Reset safety"] == Op(action=Op.RESET_SAFETY)
