"""What a ROS 2 node running rmw_zenoh sees of the bus: a Zenoh session configured as rmw_zenoh's
default session is (rmw_zenoh docs/design.md, "Default Configuration for Zenoh Sessions": peer
mode, listening on a loopback port of the OS's choice, connected to the router, gossip scouting
on, UDP multicast off) that subscribes to every data key of domain 0 and queries the liveliness
tokens of its graph."""

from __future__ import annotations

import queue
import re
from typing import Any

from services.runtime.bus import open_session
from services.runtime.settings import ZenohSettings

KEY = re.compile(
    r"^(?P<domain>\d+)/(?P<topic>.+)/(?P<pkg>\w+)::msg::dds_::(?P<name>\w+)_/(?P<hash>RIHS01_[0-9a-f]{64})$"
)
"""``<domain>/<fully qualified name>/<pkg>::msg::dds_::<Name>_/<RIHS01 hash>``."""
BRIDGED = {  # ROS topic -> ROS type: what the ROS 2 bridge publishes (docs/ros2.md)
    "/acm1/force/wrench": "geometry_msgs/msg/WrenchStamped",
    "/acm1/camera/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
    "/acm1/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/acm1/mocap/pose": "geometry_msgs/msg/PoseStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def parse_key(k: str) -> tuple[str, str, str]:
    """A data key -> (ROS topic, ROS type, type hash); AssertionError if it is not one."""
    m = KEY.match(k)
    assert m, f"not an rmw_zenoh data key: {k}"
    return "/" + m["topic"], f"{m['pkg']}/msg/{m['name']}", m["hash"]


class RosSide:
    """Samples on ``<domain>/**`` (key, payload, attachment) and liveliness tokens on
    ``@ros2_lv/<domain>/**``."""

    def __init__(self, endpoint: str, domain_id: int = 0) -> None:
        self.domain_id = domain_id
        self.session = open_session(
            ZenohSettings(mode="peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"], gossip=True)
        )
        self.samples: queue.Queue[tuple[str, bytes, bytes | None]] = queue.Queue()

        def on(s: Any) -> None:  # no Zenoh call in here: copy and queue
            att = s.attachment.to_bytes() if s.attachment is not None else None
            self.samples.put((str(s.key_expr), s.payload.to_bytes(), att))

        self.sub = self.session.declare_subscriber(f"{domain_id}/**", on)

    def tokens(self) -> set[str]:
        replies = self.session.liveliness().get(f"@ros2_lv/{self.domain_id}/**", timeout=2.0)
        return {str(r.ok.key_expr) for r in replies if r.ok}

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()
