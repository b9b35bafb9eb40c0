"""The shipped Foxglove layout of the Test 1 view, and what it refers to.

``test1.layout.json`` (beside this file, installed with the package) is a layout in the format
Foxglove's "Import layout from file" reads: the camera image with the detected (green) and
desired (red) lines (``vision/annotations``), the force plot (``controller/status.f_n`` against
the set-point ``controller/reference.f_dn``), the 3D view in ``world`` (the transform tree
``tf/frames``, ``mocap/pose``, the camera frustum and image), and three Publish buttons: engage
the e-stop, release it, reset safety.

    python -m services.foxglove.layout > test1.json     # then import it in Foxglove
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

LAYOUT_PATH = Path(__file__).with_name("test1.layout.json")


def load(path: Path = LAYOUT_PATH) -> dict[str, Any]:
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or "configById" not in data or "layout" not in data:
        raise ValueError(f"{path}: expected a Foxglove layout (configById, layout)")
    return data


def path_topic(message_path: str) -> str:
    """The topic of a message path (``controller/status.f_n`` -> ``controller/status``)."""
    return message_path.split(".", 1)[0].strip('"')


def topics(layout: dict[str, Any]) -> dict[str, set[str]]:
    """Panel id -> the topics its configuration names."""
    out: dict[str, set[str]] = {}
    for panel, cfg in layout["configById"].items():
        got: set[str] = set()
        mode = cfg.get("imageMode", {})
        got.update(t for t in (mode.get("imageTopic"), mode.get("calibrationTopic")) if t)
        got.update(mode.get("annotations", {}))
        got.update(path_topic(p["value"]) for p in cfg.get("paths", []))
        for topic, settings in cfg.get("topics", {}).items():
            got.add(topic)
            if settings.get("cameraInfoTopic"):
                got.add(settings["cameraInfoTopic"])
        if cfg.get("topicName"):
            got.add(cfg["topicName"])
        out[panel] = got
    return out


def panels(layout: dict[str, Any]) -> list[str]:
    """Panel ids placed in the layout tree, left to right."""

    def walk(node: Any) -> list[str]:
        if isinstance(node, str):
            return [node]
        return walk(node["first"]) + walk(node["second"])

    return walk(layout["layout"])


def main() -> int:
    sys.stdout.write(LAYOUT_PATH.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
