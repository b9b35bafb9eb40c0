"""`tdacm log export --format rosbag2`: a recording of the full-rate synthetic stream (plus
camera/info and health) -> a rosbag2 read back with rosbags' own reader (rosbags.rosbag2.Reader
and its deserializer), checked against the source MCAP."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from schemas import runtime_pb2
from services.recorder.synthetic import full_stream
from services.recorder.writer import McapFileSink, Recorder
from services.runtime.logfile import LogFile
from tests.support import cdr

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_000_000_000
JAZZY = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def run_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("export") / "run.mcap"
    rec = Recorder(McapFileSink(path))
    seq: dict[str, int] = {}

    def offer(topic: str, msg: object, t: int) -> None:
        seq[topic] = seq.get(topic, 0) + 1
        rec.offer(
            f"tdacm/acm1/{topic}",
            topic,
            msg.DESCRIPTOR.full_name,  # type: ignore[attr-defined]
            msg.SerializeToString(),
            t,
            seq[topic],
        )  # type: ignore[attr-defined]

    info = CameraCalibration(
        frame_id="camera",
        width=640,
        height=480,
        distortion_model="plumb_bob",
        D=[0.1, -0.2, 0.0, 0.0, 0.01],
        K=[600, 0, 319.5, 0, 610, 239.5, 0, 0, 1],
        R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
        P=[600, 0, 319.5, 0, 0, 610, 239.5, 0, 0, 0, 1, 0],
    )
    info.timestamp.seconds = 1
    offer("camera/info", info, T0)
    for item in full_stream(2.0, t0_ns=T0):
        offer(item.topic, item.msg, item.stamp_ns)
    for k, state in enumerate(("running", "degraded")):
        h = runtime_pb2.Health(service="sim", state=state, uptime_s=1.0 + k)
        h.header.stamp_ns = T0 + 500_000_000 * k
        h.counters["step_overruns"] = 3 + k
        if state == "degraded":
            h.faults.add(name="overrun", active=True, detail="rtf 0.8")
        offer("health/sim", h, h.header.stamp_ns)
    rec.close()
    return path


@pytest.fixture(scope="module")
def bag(run_mcap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bag") / "run_bag"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "services.cli.main",
            "log",
            "export",
            "--format",
            "rosbag2",
            str(run_mcap),
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    return out


def test_bag_topics_types_counts(bag: Path, run_mcap: Path) -> None:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    source = LogFile(run_mcap)
    n = {
        t: sum(1 for _ in source.messages([t]))
        for t in ("force/wrench", "camera/image", "mocap/pose", "camera/info")
    }
    # no tf/frames in this log: /tf from mocap, once the converter's 1 s wait for a tree is over
    stamps = [
        source.decode(m).transforms[0].timestamp.ToNanoseconds() for m in source.messages(["mocap/pose"])
    ]
    n_tf = sum(1 for t in stamps if t - stamps[0] >= 1_000_000_000)
    with Reader(bag) as reader:
        got = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert got == {
            "/acm1/force/wrench": ("geometry_msgs/msg/WrenchStamped", n["force/wrench"]),
            "/acm1/camera/image_raw/compressed": ("sensor_msgs/msg/CompressedImage", n["camera/image"]),
            "/acm1/camera/camera_info": ("sensor_msgs/msg/CameraInfo", 1),
            "/acm1/mocap/pose": ("geometry_msgs/msg/PoseStamped", n["mocap/pose"]),
            "/tf": ("tf2_msgs/msg/TFMessage", n_tf),
            "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", 2),
        }
        assert n["force/wrench"] == 2000 and n["camera/image"] == 60 and n_tf == 100
        for c in reader.connections:
            assert c.digest == JAZZY.hash_rihs01(c.msgtype)
            assert c.ext.serialization_format == "cdr" and len(c.ext.offered_qos_profiles) == 1
    # what `ros2 bag info` reads: the metadata's type hashes and QoS of each topic
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        assert tm["type_description_hash"] == JAZZY.hash_rihs01(tm["type"])
        qos = yaml.safe_load(tm["offered_qos_profiles"])
        # as the live bridge: images best effort (2), the rest reliable (1); all volatile (2)
        assert qos[0]["reliability"] == (2 if tm["type"].endswith("CompressedImage") else 1)
        assert qos[0]["durability"] == 2 and qos[0]["depth"] == 10


def test_bag_mcap_is_what_rosbag2_storage_mcap_reads(bag: Path) -> None:
    """Read with the mcap library, not rosbags: profile ros2, one ros2msg schema per type
    carrying the message definition, CDR channels, the rosbag2 metadata record; payloads
    decode with the independent CDR reader."""
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert summary is not None
        for sc in summary.schemas.values():
            assert sc.encoding == "ros2msg" and sc.name in cdr.BY_TYPE
        assert (
            "Header header"
            in summary.schemas[
                next(c.schema_id for c in summary.channels.values() if c.topic == "/acm1/force/wrench")
            ].data.decode()
        )
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert [m.name for m in r.iter_metadata()] == ["rosbag2"]
        n = 0
        for schema, _, msg in r.iter_messages():
            assert schema is not None
            cdr.BY_TYPE[schema.name](msg.data)
            n += 1
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert n == meta["message_count"] and meta["version"] == 8


def test_bag_values_match_the_source(bag: Path, run_mcap: Path) -> None:
    source = LogFile(run_mcap)
    src_w = [source.decode(m) for m in source.messages(["force/wrench"])]
    src_img = [m for m in source.messages(["camera/image"])]
    with Reader(bag) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        wrenches = [
            (t, JAZZY.deserialize_cdr(raw, "geometry_msgs/msg/WrenchStamped"))
            for _, t, raw in reader.messages([by_topic["/acm1/force/wrench"]])
        ]
        k = 417
        w, s = wrenches[k][1], src_w[k]
        assert w.header.stamp.sec * 10**9 + w.header.stamp.nanosec == s.header.stamp_ns
        assert w.header.frame_id == "ft_link"
        assert (w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y) == (
            s.wrench.linear.z,
            s.wrench.angular.x,
            s.wrench.angular.y,
        )
        # bag time = the recorder's log time
        assert [t for t, _ in wrenches] == [m.log_time for m in source.messages(["force/wrench"])]
        _, _, raw = next(iter(reader.messages([by_topic["/acm1/camera/image_raw/compressed"]])))
        img = JAZZY.deserialize_cdr(raw, "sensor_msgs/msg/CompressedImage")
        assert img.format == "jpeg" and bytes(img.data) == source.decode(src_img[0]).data
        _, _, raw = next(iter(reader.messages([by_topic["/acm1/camera/camera_info"]])))
        ci = JAZZY.deserialize_cdr(raw, "sensor_msgs/msg/CameraInfo")
        assert ci.header.frame_id == "camera_optical_frame" and (ci.width, ci.height) == (640, 480)
        np.testing.assert_array_equal(ci.k, [600, 0, 319.5, 0, 610, 239.5, 0, 0, 1])
        np.testing.assert_array_equal(ci.d, [0.1, -0.2, 0.0, 0.0, 0.01])
        diags = [
            JAZZY.deserialize_cdr(raw, "diagnostic_msgs/msg/DiagnosticArray")
            for _, _, raw in reader.messages([by_topic["/diagnostics"]])
        ]
        ok, bad = diags[0].status[0], diags[1].status[0]
        assert (ok.level, ok.name, ok.hardware_id) == (0, "tdacm/sim", "acm1")
        assert (bad.level, bad.message) == (2, "degraded: overrun")
        assert {v.key: v.value for v in bad.values}["counter.step_overruns"] == "4"


def test_export_refuses_an_existing_directory(run_mcap: Path, tmp_path: Path) -> None:
    from services.cli.log import main

    assert main(["export", "--format", "rosbag2", str(run_mcap), str(tmp_path)]) == 2
