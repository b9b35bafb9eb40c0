"""ROS 2 interop without ROS (``tdacm run ros2``): a curated set of topics republished in
rmw_zenoh's format, so that ``ros2 topic list`` / ``ros2 topic echo`` on a ROS 2 Jazzy (or later)
machine running ``rmw_zenoh_cpp`` see them (docs/ros2.md: how to connect, what is published,
the frame table).

It reads ``force/wrench``, ``camera/image``, ``camera/info``, ``mocap/pose``, ``tf/frames`` and
``health/*``, converts them (`services.ros2.convert`, shared with ``tdacm log export --format
rosbag2``), serialises them to CDR with rosbags and publishes each on its rmw_zenoh key with the
attachment and liveliness tokens a ROS node expects (`services.ros2.rmw`). It only subscribes
and publishes on new keys: nothing it does can block the stack's publishers.
"""

from __future__ import annotations

import time
from typing import Any, Literal

from pydantic import Field
from rosbags.serde import SerdeError

from services.ros2 import convert as cv
from services.ros2.rmw import BEST_EFFORT, RELIABLE, Qos, RosNode
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.observe import StampDecimator, subscribe_observer

FAST_QUEUE = 4000  # 1 kHz wrench samples kept between loop passes
SLOW_QUEUE = 8
BAD_INPUT = "bad_input"


class Ros2Settings(ServiceSettings):
    domain_id: int = Field(0, ge=0, le=232, description="ROS_DOMAIN_ID of the ROS 2 graph")
    namespace: str = Field(
        "", description="ROS namespace of the node and its relative topics (empty: /<robot>)"
    )
    node_name: str = Field("tdacm_bridge", pattern=r"^[A-Za-z][A-Za-z0-9_]*$", description="ROS node name")
    world_frame: Literal["map", "odom"] = Field("map", description="REP-105 name of our world")
    world_convention: Literal["flu", "enu"] = Field(
        "enu",
        description="axes of our world (as the vehicle's setting): enu = x east, y north "
        "(REP-103, passed through as is); flu = x north, y west (rotated into ENU)",
    )
    ros_world: Literal["enu", "ned"] = Field(
        "enu", description="axes of the ROS world frame (REP-103: ENU; ned adds the _ned suffix)"
    )
    pose_child: str = Field("uav", description="mocap/pose child republished as PoseStamped")
    frames: dict[str, str] = Field(
        default_factory=dict, description="our frame -> ROS frame overrides of the table"
    )
    wrench_hz: float = Field(
        0.0, ge=0.0, description="republish force/wrench at most this often (stamp time; 0: every sample)"
    )
    image_hz: float = Field(0.0, ge=0.0, description="same for camera/image (0: every frame)")
    depth: int = Field(10, ge=1, description="KEEP_LAST depth announced in the QoS")


class Ros2Service(Service[Ros2Settings]):
    name = "ros2"
    settings_type = Ros2Settings

    def setup(self) -> None:
        s = self.settings
        assert self.session is not None
        self.ns = s.namespace or f"/{s.robot}"
        self.conv = cv.Converter(
            world_frame=s.world_frame,
            world_convention=s.world_convention,
            ros_world=s.ros_world,
            pose_child=s.pose_child,
            hardware_id=s.robot,
            frames=dict(s.frames),
        )
        self.node = RosNode(self.session, s.domain_id, self.ns, s.node_name)
        for topic, ros_type in cv.ROS_TOPICS:
            best_effort = ros_type in cv.BEST_EFFORT_TYPES
            qos = Qos(reliability=BEST_EFFORT if best_effort else RELIABLE, depth=s.depth)
            self.node.publisher(cv.resolve(self.ns, topic), ros_type, cv.type_hash(ros_type), qos)
        self._bad: dict[str, str] = {}  # topic -> why its last message was not republished
        self._bad_logged = 0.0
        periods = {"force/wrench": s.wrench_hz, "camera/image": s.image_hz}
        self.decimator = StampDecimator({k: int(1e9 / hz) for k, hz in periods.items() if hz > 0})
        subscribe_observer(self, cv.SOURCES, self._handler, fast=("force/wrench",),
                           fast_queue=FAST_QUEUE, slow_queue=SLOW_QUEUE, fast_dispatch="tick")
        # the wrench ring is drained at least this often when nothing else wakes the loop
        self.every(0.01, self._drain)
        self.log.info(
            "ROS 2 node %s/%s on domain %d (zid %s)",
            self.ns.rstrip("/"),
            s.node_name,
            s.domain_id,
            self.node.node.zid,
        )

    def _drain(self, now_ns: int) -> None:
        """Nothing to do: the timer's wake-up handles the pending ``dispatch="tick"`` wrenches."""

    def _handler(self, topic: str) -> Any:
        def on(msg: Any) -> None:
            if self.decimator.skip(topic, msg):
                self.health.count("decimated")
                return
            try:
                outs = [(t, cv.serialize(m, ros_type)) for t, ros_type, m in self.conv.convert(topic, msg)]
            except (ValueError, TypeError, SerdeError) as exc:
                self._bad_input(topic, exc)
                return
            if self._bad.pop(topic, None) is not None:  # this topic converts again
                self.health.set_fault(BAD_INPUT, bool(self._bad), "; ".join(sorted(self._bad.values())))
            for ros_topic, cdr in outs:
                self.node.publishers[cv.resolve(self.ns, ros_topic)].put(cdr)
                self.health.count(f"ros2_out.{ros_topic.strip('/')}")
            for name, n in self.conv.stats.items():
                delta = n - self.health.counter(name)
                if delta:
                    self.health.count(name, delta)

        return on

    def _bad_input(self, topic: str, exc: Exception) -> None:
        """A message that does not convert (a zero quaternion, a CameraInfo matrix of the wrong
        size, ...) is not republished: counted, logged at most every 5 s, and the ``bad_input``
        fault (not a trip fault: the bridge only observes) stays on until that topic converts
        again."""
        self.health.count(f"bad_input.{topic}")
        self._bad[topic] = f"{topic}: {type(exc).__name__}: {exc}"
        self.health.set_fault(BAD_INPUT, True, "; ".join(sorted(self._bad.values())))
        now = time.monotonic()
        if now - self._bad_logged > 5.0:
            self._bad_logged = now
            self.log.warning("not republished: %s", self._bad[topic])

    def teardown(self) -> None:
        self.node.close()


def main(argv: list[str] | None = None) -> int:
    return run_service(Ros2Service, argv)
