"""Rerun viewer: offline conversion of a full-topic log, decimation, columns, live save/serve.

What the .rrd holds is read back with the Rerun CLI of the wheel (``rerun rrd verify`` and
``rerun rrd print -v``), not with our code.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import psutil
import pytest

from schemas import controller_pb2, force_pb2, runtime_pb2, sim_pb2, vision_pb2
from services.recorder.synthetic import full_stream
from services.recorder.writer import McapFileSink, Recorder
from tdacm.lines import line_in_image
from tests.support.bus import Bus

RERUN = Path(sys.executable).with_name("rerun")
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
SECONDS = 2.0
K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])


def _truth(t: int, k: int) -> sim_pb2.SimTruth:
    m = sim_pb2.SimTruth()
    m.header.stamp_ns = t
    m.uav.position.z = 1.0
    m.uav.orientation.w = 1.0
    m.tip.orientation.w = 1.0
    m.camera.orientation.w = 1.0
    for i in range(10):
        p = m.backbone.add()
        p.y, p.z = 0.05 * i, 1.0 - 0.001 * k
    m.normal_force = 2.5
    return m


def _status(t: int) -> controller_pb2.ControllerStatus:
    m = controller_pb2.ControllerStatus(e_s=[0.01, -0.02, 0.0, 0.1, 0.2, 0.3], e_f=0.1, f_n=2.4)
    m.header.stamp_ns = t
    return m


def _lines(t: int) -> vision_pb2.LineFeatures:
    m = vision_pb2.LineFeatures(n_reference=3)
    m.header.stamp_ns = t
    for i in range(3):
        ln = m.lines.add(id=i, theta=0.1 * i, rho=0.05)
        ln.segment.x1, ln.segment.y1, ln.segment.x2, ln.segment.y2 = 100, 100 + i, 500, 300
    return m


def _write_log(path: Path) -> None:
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

    rec = Recorder(McapFileSink(path))
    seq: dict[str, int] = defaultdict(int)

    def put(topic: str, msg, t: int) -> None:
        seq[topic] += 1
        rec.offer("tdacm/acm1/" + topic, topic, msg.DESCRIPTOR.full_name,
                  msg.SerializeToString(), t, seq[topic])

    info = CameraCalibration(width=640, height=480, K=K.ravel().tolist(), frame_id="camera")
    ref = controller_pb2.Reference(s_d=[0.0, 0.1, 1.0, -0.2, -1.0, 0.05], line_ids=[0, 1, 2],
                                   f_dn=2.5)
    for k, it in enumerate(full_stream(SECONDS, seed=2)):
        t = it.stamp_ns
        put(it.topic, it.msg, t)
        if it.topic == "force/wrench":
            ms = (t - 1_000_000_000) // 1_000_000
            put("controller/status", _status(t), t)
            if ms % 2 == 0:
                put("sim/truth", _truth(t, k), t)
            if ms % 33 == 0:
                put("vision/lines", _lines(t), t)
            if ms % 100 == 0:
                info.timestamp.seconds, info.timestamp.nanos = divmod(t, 10**9)
                put("camera/info", info, t)
                ref.header.stamp_ns = t
                put("controller/reference", ref, t)
    rec.close()


def _rrd_rows(rrd: Path) -> dict[tuple[str, str], int]:
    """(entity, component column) -> rows, from `rerun rrd print -v`."""
    r = subprocess.run([str(RERUN), "rrd", "print", "-v", str(rrd)], capture_output=True,
                       text=True, env=ENV, timeout=60, check=True)
    rows: dict[tuple[str, str], int] = defaultdict(int)
    pat = re.compile(r"with (\d+) rows .* - (\S+) - data columns: \[([^\]]*)\]")
    for line in r.stdout.splitlines():
        m = pat.search(line)
        if m:
            for col in m.group(3).split():
                comp = col.split("@", 1)[1] if "@" in col else col
                rows[(m.group(2), comp)] += int(m.group(1))
    return rows


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("viewer") / "run.mcap"
    _write_log(p)
    return p


def test_view_converts_with_decimation_and_columns(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.rrd"
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "view", str(log), "-o",
                        str(out)], capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    v = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True,
                       text=True, env=ENV, timeout=60)
    assert v.returncode == 0, v.stderr + v.stdout
    rows = _rrd_rows(out)
    n_ms = int(SECONDS * 1000)
    # 1 kHz signals: every sample, in columnar chunks
    assert rows[("/plots/force", "Scalars:scalars")] == n_ms
    assert rows[("/plots/e_s", "Scalars:scalars")] == n_ms
    # images <= 10 Hz (from 30 Hz), 3D <= 30 Hz (from 500 Hz)
    n_img = rows[("/world/camera/image", "EncodedImage:blob")]
    assert 0 < n_img <= SECONDS * 10 + 1
    n_arm = rows[("/world/arm/backbone", "LineStrips3D:strips")]
    assert SECONDS * 30 * 0.8 <= n_arm <= SECONDS * 30 + 1
    for entity in ("/world/camera/image/detected", "/world/camera/image/desired"):
        assert rows[(entity, "LineStrips2D:strips")] > 0, entity
    assert rows[("/world/camera/image", "Pinhole:image_from_camera")] == 1
    assert rows[("/world/wall/target", "LineStrips3D:strips")] == 1
    assert rows[("/world/mocap/uav", "Transform3D:translation")] > 0


def test_native_rerun_convert_accepts_the_log(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "native.rrd"
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "view", str(log), "-o",
                        str(out), "--native"], capture_output=True, text=True, env=ENV,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    rows = _rrd_rows(out)
    assert any(e.startswith("/camera/image") for e, _ in rows)


@pytest.mark.parametrize("theta", np.linspace(-math.pi, math.pi, 13))
def test_line_in_image_endpoints_on_line_and_border(theta: float) -> None:
    rho = 0.1
    seg = line_in_image(theta, rho, K, 640, 480)
    assert seg is not None
    for u, v in seg:
        x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
        assert abs(x * math.sin(theta) + y * math.cos(theta) - rho) < 1e-12
        on_border = min(abs(u), abs(u - 640), abs(v), abs(v - 480)) < 1e-9
        assert on_border
    assert line_in_image(0.0, 10.0, K, 640, 480) is None  # y = 10: far below the image


def _wrench(t: int) -> force_pb2.WrenchStamped:
    m = force_pb2.WrenchStamped()
    m.header.stamp_ns = t
    m.wrench.linear.z = -2.5
    return m


@pytest.mark.parametrize("scalar_hz, rows_expected", [(0, 300), (100, 30)])
def test_live_save_mode(run_service, bus: Bus, tmp_path: Path, scalar_hz: float,
                        rows_expected: int) -> None:
    out = tmp_path / "live.rrd"
    v = run_service("viewer", "mode=save", f"out={out}", f"scalar_hz={scalar_hz}")
    # health is published once setup() has declared the subscriptions
    bus.wait_for("health/viewer", runtime_pb2.Health, timeout=20)
    t0 = time.time_ns()
    for i in range(300):
        bus.publish("force/wrench", _wrench(t0 + i * 1_000_000))
        bus.publish("controller/status", _status(t0 + i * 1_000_000))
        time.sleep(0.001)
    time.sleep(0.5)
    assert v.stop() == 0, v.output()
    rows = _rrd_rows(out)
    # scalar_hz: one sample per 10 ms of stamp time out of the 1 kHz stream (by stamp, so exact)
    assert rows[("/plots/force", "Scalars:scalars")] == rows_expected
    assert rows[("/plots/e_f", "Scalars:scalars")] == rows_expected


def _serving_viewer(run_service):
    """A viewer in serve mode, once its Rerun proxy is up."""
    v = run_service("viewer", "mode=serve")
    deadline = time.monotonic() + 20
    while "serving on" not in v.output():
        assert time.monotonic() < deadline and v.alive(), v.output()
        time.sleep(0.1)
    return v


def test_serve_mode_listens_on_loopback_only(run_service, bus: Bus) -> None:
    v = _serving_viewer(run_service)
    port = int(re.search(r"rerun\+http://127\.0\.0\.1:(\d+)/proxy", v.output()).group(1))
    listeners = [c for c in psutil.net_connections(kind="tcp")
                 if c.status == psutil.CONN_LISTEN and c.laddr.port == port]
    assert listeners and all(c.laddr.ip == "127.0.0.1" for c in listeners)
    proxy = psutil.Process(v.pid).children(recursive=True)
    assert proxy, "the proxy runs as the viewer's child"
    assert v.stop() == 0, v.output()
    _, alive = psutil.wait_procs(proxy, timeout=10)
    assert not alive, f"left behind: {[p.cmdline() for p in alive]}"


def test_serve_mode_proxy_dies_with_a_killed_viewer(run_service, bus: Bus) -> None:
    v = _serving_viewer(run_service)
    proxy = psutil.Process(v.pid).children(recursive=True)
    assert proxy
    v.signal(signal.SIGKILL)
    _, alive = psutil.wait_procs(proxy, timeout=10)
    assert not alive, f"left behind: {[p.cmdline() for p in alive]}"
