"""A tdacm MCAP log -> a rosbag2 (MCAP storage, CDR), for ``ros2 bag info`` / ``ros2 bag play``.

``tdacm log export --format rosbag2 RUN.mcap OUT/`` writes the topics the live bridge
publishes (the same `Converter`, so a bag and ``tdacm run ros2`` agree message for message),
each message at the log time it was recorded (the receive time, as ``ros2 bag record`` keeps).
Messages are decoded with the log's own embedded schemas (`LogFile`).
"""

from __future__ import annotations

import logging
from collections import Counter
from pathlib import Path
from typing import Literal

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from services.ros2 import convert as cv
from services.runtime.logfile import LogFile
from tdacm.errors import DecodeError

log = logging.getLogger(__name__)

BAG_VERSION: Literal[8, 9] = 8  # rosbag2's metadata version with type hashes, which Jazzy reads
_UNSET = QosTime(0, 0)  # rmw's "default" duration (infinite)


def offered_qos(ros_type: str) -> Qos:
    """What the live bridge offers (volatile, keep last 10; images best effort, the rest
    reliable), so that ``ros2 bag play`` republishes with the same QoS."""
    best_effort = ros_type in cv.BEST_EFFORT_TYPES
    return Qos(
        QosHistory.KEEP_LAST,
        10,
        QosReliability.BEST_EFFORT if best_effort else QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        _UNSET,
        _UNSET,
        QosLiveliness.AUTOMATIC,
        _UNSET,
        False,
    )


def _bridged(topic: str) -> bool:
    return topic.startswith("health/") or topic in cv.SOURCES


def robot_of(lf: LogFile) -> str:
    """The robot name of a log, from its first key expression (``tdacm/<robot>/...``)."""
    for m in lf.messages():
        parts = m.key_expr.split("/")
        if len(parts) > 2 and parts[0] == "tdacm":
            return parts[1]
    return "acm1"


def export_rosbag2(
    src: str | Path,
    out: str | Path,
    *,
    namespace: str | None = None,
    ros_world: Literal["enu", "ned"] = "enu",
    world_convention: Literal["flu", "enu"] = "enu",
) -> dict[str, int]:
    """Write the bag directory `out` (which must not exist) from the log `src`; returns the
    message count per ROS topic. Undecodable messages are skipped and counted under
    ``"(skipped)"``."""
    lf = LogFile(src)
    robot = robot_of(lf)
    ns = namespace or f"/{robot}"
    conv = cv.Converter(ros_world=ros_world, world_convention=world_convention, hardware_id=robot)
    counts: Counter[str] = Counter()
    with Writer(Path(out), version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as bag:
        conns = {}
        for m in lf.ordered():
            if not _bridged(m.topic):
                continue
            try:
                outs = conv.convert(m.topic, lf.decode(m))
            except (DecodeError, ValueError) as exc:
                counts["(skipped)"] += 1
                log.warning("%s: a %s message at %d was skipped: %s", src, m.topic, m.log_time, exc)
                continue
            for ros_topic, ros_type, msg in outs:
                topic = cv.resolve(ns, ros_topic)
                if topic not in conns:
                    conns[topic] = bag.add_connection(
                        topic, ros_type, typestore=cv.TYPESTORE, offered_qos_profiles=[offered_qos(ros_type)]
                    )
                bag.write(conns[topic], m.log_time, cv.serialize(msg, ros_type))
                counts[topic] += 1
    return dict(counts)
