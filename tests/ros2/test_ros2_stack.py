"""The issue's check on the whole sim stack: ``tdacm up deploy/sim.yaml --profile ros2 --for 30``,
and a session like a ROS 2 node's (rmw_zenoh's default peer) subscribed to ``0/**``: every key is
an rmw_zenoh data key whose type hash equals rosbags' RIHS01 of the type it names, every payload
decodes with rosbags and with the independent reader, and all six bridged topics arrive."""

from __future__ import annotations

import queue
import struct
import time
from collections import Counter
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from services.runtime.logfile import LogFile
from tests.support.cdr import BY_TYPE
from tests.support.procs import REPO, Proc, free_port, tdacm_argv
from tests.support.rmw_peer import RosSide, parse_key

JAZZY = get_typestore(Stores.ROS2_JAZZY)
RUN_S = 30
START_TIMEOUT_S = 180.0  # the router comes up within seconds; slack for a loaded machine
TOPICS = {
    "/acm1/force/wrench": "geometry_msgs/msg/WrenchStamped",
    "/acm1/camera/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
    "/acm1/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/acm1/mocap/pose": "geometry_msgs/msg/PoseStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
TREE = {
    ("map", "base_link"),
    ("base_link", "arm_base_link"),
    ("arm_base_link", "tip_link"),
    ("tip_link", "camera_optical_frame"),
    ("tip_link", "ft_link"),
}


def _connect(endpoint: str, up: Proc) -> RosSide:
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            return RosSide(endpoint)
        except Exception:
            assert time.monotonic() < deadline and up.alive(), up.output()[-3000:]
            time.sleep(0.5)


def _drain(
    ros: RosSide, up: Proc, counts: Counter[str], tokens: set[str], edges: set[tuple[str, str]]
) -> dict[str, list[int]]:
    """Check and count every sample until the stack exits; query the tokens once all topics
    are seen (they live as long as the bridge does); collect /tf's (parent, child) edges.
    Returns each topic's attachment sequence numbers."""
    seqs: dict[str, list[int]] = {}
    deadline = time.monotonic() + RUN_S + START_TIMEOUT_S
    while up.alive() or not ros.samples.empty():
        assert time.monotonic() < deadline, "tdacm up did not stop after --for"
        try:
            k, payload, att = ros.samples.get(timeout=0.5)
        except queue.Empty:
            continue
        topic, ros_type, h = parse_key(k)
        assert TOPICS.get(topic) == ros_type, k
        assert h == JAZZY.hash_rihs01(ros_type), k
        assert att is not None and len(att) == 33, k
        JAZZY.deserialize_cdr(payload, ros_type)
        decoded = BY_TYPE[ros_type](payload)
        if topic == "/tf":
            edges.update((e["frame_id"], e["child_frame_id"]) for e in decoded)
        counts[topic] += 1
        seqs.setdefault(topic, []).append(struct.unpack_from("<q", att)[0])
        if not tokens and set(counts) == set(TOPICS) and up.alive():
            tokens |= ros.tokens()
    return seqs


@pytest.mark.slow
def test_sim_stack_with_the_ros2_profile(tmp_path: Path) -> None:
    port = free_port()
    env = {"TDACM_PORT": str(port), "TDACM_REC_DIR": str(tmp_path)}
    argv = tdacm_argv("up", str(REPO / "deploy/sim.yaml"), "--profile", "ros2", "--for", str(RUN_S))
    up = Proc(argv, env=env, cwd=REPO)
    counts: Counter[str] = Counter()
    tokens: set[str] = set()
    edges: set[tuple[str, str]] = set()
    try:
        ros = _connect(f"tcp/127.0.0.1:{port}", up)
        try:
            seqs = _drain(ros, up, counts, tokens, edges)
        finally:
            ros.close()
    finally:
        if up.alive():
            up.kill()
    assert up.wait(10) == 0, up.output()[-3000:]
    assert set(counts) == set(TOPICS), (dict(counts), up.output()[-3000:])
    # nothing lost on the way: each publisher's sequence runs 1, 2, 3, ... and the F/T stream
    # has as many samples as the recorder wrote (within the start and stop skew of the two)
    for topic, s in seqs.items():
        assert s == list(range(1, len(s) + 1)), topic
    (rec,) = tmp_path.glob("sim_*.mcap")
    recorded = sum(1 for _ in LogFile(rec).messages(["force/wrench"]))
    print("ROS 2 samples per topic:", dict(counts), "; force/wrench recorded:", recorded)
    print("/tf edges:", sorted(edges))
    assert abs(counts["/acm1/force/wrench"] - recorded) <= 0.1 * recorded, recorded
    # /tf: the sim's whole tree where it publishes tf/frames, else mocap's world -> uav
    tree = any(True for _ in LogFile(rec).messages(["tf/frames"]))
    assert ("map", "base_link") in edges
    if tree:
        assert edges >= TREE, edges
    [node] = [t for t in tokens if "/NN/" in t]
    assert node.endswith("/NN/%/%acm1/tdacm_bridge")
    published = {t.split("/")[9].replace("%", "/") for t in tokens if "/MP/" in t}
    assert published == set(TOPICS)
