"""The issue's check on the whole sim stack: ``tdacm up deploy/sim.yaml --profile ros2`` (with the
Foxglove profile beside it: one run for this test and tests/foxglove/test_foxglove_stack.py,
tests/support/bridges_stack.py), and a session like a ROS 2 node's (rmw_zenoh's default peer)
subscribed to ``0/**``: every key is an rmw_zenoh data key whose type hash equals rosbags'
RIHS01 of the type it names, every payload decodes with rosbags and with the independent
reader, and all six bridged topics arrive."""

from __future__ import annotations

import struct
from collections import Counter

import pytest
from rosbags.typesys import Stores, get_typestore

from services.runtime.logfile import LogFile
from tests.support.bridges_stack import BridgesRun
from tests.support.cdr import BY_TYPE
from tests.support.rmw_peer import BRIDGED, parse_key

JAZZY = get_typestore(Stores.ROS2_JAZZY)
TREE = {
    ("map", "base_link"),
    ("base_link", "arm_base_link"),
    ("arm_base_link", "tip_link"),
    ("tip_link", "camera_optical_frame"),
    ("tip_link", "ft_link"),
}


def _check_samples(run: BridgesRun) -> tuple[Counter[str], set[tuple[str, str]],
                                              dict[str, list[int]]]:
    """Every ROS-side sample is an rmw_zenoh data key of its type with rosbags' hash, decodes
    with rosbags and with the independent reader: (count per topic, /tf's (parent, child)
    edges, each topic's attachment sequence numbers)."""
    counts: Counter[str] = Counter()
    edges: set[tuple[str, str]] = set()
    seqs: dict[str, list[int]] = {}
    for k, payload, att in run.ros_samples:
        topic, ros_type, h = parse_key(k)
        assert BRIDGED.get(topic) == ros_type, k
        assert h == JAZZY.hash_rihs01(ros_type), k
        assert att is not None and len(att) == 33, k
        JAZZY.deserialize_cdr(payload, ros_type)
        decoded = BY_TYPE[ros_type](payload)
        if topic == "/tf":
            edges.update((e["frame_id"], e["child_frame_id"]) for e in decoded)
        counts[topic] += 1
        seqs.setdefault(topic, []).append(struct.unpack_from("<q", att)[0])
    return counts, edges, seqs


@pytest.mark.slow
def test_sim_stack_with_the_ros2_profile(bridges_stack: BridgesRun) -> None:
    run = bridges_stack
    assert run.rc == 0, run.output[-3000:]
    assert run.ros_errors == []
    counts, edges, seqs = _check_samples(run)
    tokens = run.tokens
    assert set(counts) == set(BRIDGED), (dict(counts), run.output[-3000:])
    # nothing lost on the way: each publisher's sequence runs 1, 2, 3, ... and the F/T stream
    # has as many samples as the recorder wrote (within the start and stop skew of the two)
    for topic, s in seqs.items():
        assert s == list(range(1, len(s) + 1)), topic
    (rec,) = run.rec_dir.glob("sim_*.mcap")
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
    assert published == set(BRIDGED)
