"""Hardware-in-the-loop: the Vicon emulator follows ``sim/truth`` (mapped into its own frame),
and the unchanged mocap service maps it back: the pose on the bus is the simulated pose."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import sim_pb2
from tests.support.bus import Bus
from tests.support.procs import Proc

WAIT_S = 20.0
TOL_M = 1e-9
P_UAV = (0.3, -0.75, 1.2)
Q_UAV = (0.0, 0.0, float(np.sin(0.35)), float(np.cos(0.35)))    # yaw 0.7 rad
VICON_IN_WORLD = "{xyz: [1.0, 2.0, 0.0], quat_xyzw: [0, 0, 1, 0]}"  # Vicon axes turned 180 deg
BODY_IN_OBJECT = "{xyz: [0.0, 0.0, -0.04]}"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("bus_input", ["truth", "frames"])
def test_mocap_service_against_the_simulated_pose(bus: Bus, run_service: Callable[..., Proc],
                                                  bus_input: str) -> None:
    stop = threading.Event()

    def publish_truth() -> None:
        while not stop.is_set():
            if bus_input == "truth":
                m = sim_pb2.SimTruth()
                m.header.stamp_ns = time.monotonic_ns()
                p, o, topic = m.uav.position, m.uav.orientation, "sim/truth"
            else:                      # the sim's mocap output, remapped to sim/mocap/pose
                m = FrameTransforms()
                tf = m.transforms.add(parent_frame_id="world", child_frame_id="uav")
                p, o, topic = tf.translation, tf.rotation, "sim/mocap/pose"
            p.x, p.y, p.z = P_UAV
            o.x, o.y, o.z, o.w = Q_UAV
            bus.publish(topic, m)
            stop.wait(0.01)

    t = threading.Thread(target=publish_truth, daemon=True)
    t.start()
    port = free_udp_port()
    try:
        run_service("mocap", f"port={port}", f"T_world_vicon={VICON_IN_WORLD}",
                    f"objects={{acm1_uav: {{frame: uav, T_obj_body: {BODY_IN_OBJECT}}}}}")
        run_service("mocap.emulator", "source=bus", f"dest_port={port}", f"bus_input={bus_input}",
                    f"T_world_vicon={VICON_IN_WORLD}",
                    f"objects=[{{name: acm1_uav, truth: uav, T_obj_body: {BODY_IN_OBJECT}}}]")

        def matches(m: FrameTransforms) -> bool:
            tf = next((x for x in m.transforms if x.child_frame_id == "uav"), None)
            if tf is None:
                return False
            p = (tf.translation.x, tf.translation.y, tf.translation.z)
            q = np.array([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
            return bool(np.allclose(p, P_UAV, atol=TOL_M) and abs(abs(q @ Q_UAV) - 1) < 1e-9)

        bus.wait_for("mocap/pose", FrameTransforms, matches, WAIT_S)
    finally:
        stop.set()
        t.join(2)
