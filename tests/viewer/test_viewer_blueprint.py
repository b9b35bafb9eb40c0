"""The Rerun blueprint the viewer ships with (services/viewer/blueprint.py), read back with the
Rerun CLI of the wheel (``rerun rrd print -vvv``), not with our code.

- ``tdacm view --blueprint OUT.rbl`` writes a blueprint holding the five views (3D, the camera
  image, force against set-point, ||e_s||, health), each with its Rerun class, title and origin.
- The live viewer's ``.rrd`` carries that blueprint as its default, and every view has data:
  the frames of ``tf/frames`` (the camera placed by it, with no ``sim/truth``), the image's
  pinhole, ``f_n``, ``f_d``, ``e_s_norm`` and the services' health entries.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import controller_pb2, runtime_pb2
from tests.support.bus import Bus

RERUN = Path(sys.executable).with_name("rerun")
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
ROOT = Path(__file__).resolve().parents[2]
# (Rerun's view class, title, origin) of each view the layout must have
EXPECTED = {
    ("3D", "3D", "world"),
    ("2D", "Camera: detected and desired lines", "world/camera/image"),
    ("TimeSeries", "Normal force f_n and set-point f_d (N)", "plots"),
    ("TimeSeries", "||e_s||", "plots"),
    ("TextLog", "Health", "health"),
}
VIEW_ROW = re.compile(r"┆\s*\[(\w+)\]\s*┆\s*\[([^\]]+)\]\s*┆\s*\[([^\]]+)\]\s*│")


def _print(path: Path, level: str = "-vvv") -> str:
    r = subprocess.run(
        [str(RERUN), "rrd", "print", level, str(path)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
        check=True,
    )
    return r.stdout


def _views(text: str) -> set[tuple[str, str, str]]:
    """(class, display name, origin) of every ViewBlueprint row in ``rerun rrd print -vvv``."""
    out = set()
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if "ViewBlueprint:class_identifier" in line and "ViewBlueprint:space_origin" in line:
            for row in lines[i + 1 : i + 12]:
                m = VIEW_ROW.search(row) if row.lstrip("│ ").startswith("row_") else None
                if m:
                    out.add((m.group(1), m.group(2).strip(), m.group(3).strip()))
                    break
    return out


def test_the_shipped_blueprint_has_the_five_views(tmp_path: Path) -> None:
    rbl = tmp_path / "tdacm.rbl"
    r = subprocess.run(
        [sys.executable, "-m", "services.cli.main", "view", "--blueprint", str(rbl)],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=ROOT,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    described = json.loads(r.stdout)["views"]
    assert {d["name"] for d in described} == {name for _, name, _ in EXPECTED}
    assert _views(_print(rbl)) == EXPECTED


def _frames(t_ns: int) -> FrameTransforms:
    m = FrameTransforms()
    for parent, child, x in (
        ("world", "uav", 1.0),
        ("uav", "arm_base", 0.15),
        ("arm_base", "tip", 0.5),
        ("tip", "camera", 0.02),
        ("tip", "ft", 0.0),
    ):
        tf = m.transforms.add(parent_frame_id=parent, child_frame_id=child)
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(t_ns, 1_000_000_000)
        tf.translation.x = x
        tf.rotation.w = 1.0
    return m


def test_the_live_viewer_opens_on_it_and_fills_every_view(run_service, bus: Bus, tmp_path: Path) -> None:
    out = tmp_path / "live.rrd"
    v = run_service("viewer", "mode=save", f"out={out}", "scalar_hz=0")
    bus.wait_for("health/viewer", runtime_pb2.Health, timeout=20)
    info = CameraCalibration(width=640, height=480, K=[500.0, 0, 320, 0, 500.0, 240, 0, 0, 1])
    ref = controller_pb2.Reference(s_d=[0.0, 0.1, 1.0, -0.2, -1.0, 0.05], line_ids=[0, 1, 2], f_dn=2.5)
    t0 = time.time_ns()
    for i in range(40):
        t = t0 + i * 40_000_000
        info.timestamp.seconds, info.timestamp.nanos = divmod(t, 1_000_000_000)
        ref.header.stamp_ns = t
        st = controller_pb2.ControllerStatus(e_s=[0.3, 0.4], e_f=0.1, f_n=2.4)
        st.header.stamp_ns = t
        for topic, msg in (
            ("tf/frames", _frames(t)),
            ("camera/info", info),
            ("controller/reference", ref),
            ("controller/status", st),
        ):
            bus.publish(topic, msg)
        time.sleep(0.02)
    time.sleep(1.0)  # the viewer's own health (and the router's) have come by now
    assert v.stop() == 0, v.output()
    text = _print(out)
    assert _views(text) == EXPECTED, "the .rrd's default blueprint"
    rows = re.findall(r"with (\d+) rows .* - (\S+) - data columns: \[([^\]]*)\]", _print(out, "-v"))
    have = {(e, c.split("@", 1)[-1]) for _, e, cols in rows for c in cols.split()}
    for entity, comp in (
        ("/world/camera", "Transform3D:translation"),
        ("/world/ft", "Transform3D:translation"),
        ("/world/camera/axes", "Arrows3D:vectors"),
        ("/world/camera/image", "Pinhole:image_from_camera"),
        ("/plots/f_n", "Scalars:scalars"),
        ("/plots/f_d", "Scalars:scalars"),
        ("/plots/e_s_norm", "Scalars:scalars"),
        ("/health/viewer", "TextLog:text"),
    ):
        assert (entity, comp) in have, (entity, comp, sorted(e for e, _ in have))
    # ||e_s|| of (0.3, 0.4) is 0.5: the value as Rerun stores it
    block = text[text.index("/plots/e_s_norm") :]
    assert re.search(r"\[0\.5\]", block[:20000]), "||e_s|| = 0.5 in the e_s_norm column"
