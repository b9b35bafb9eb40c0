"""The mocap service against the Vicon emulator: separate processes, real UDP, real router.

Checks: mm/rad on the wire become metres and quaternions in ``world`` through the configured
frame mapping (computed independently here); no frame is lost on a clean stream; packet loss, a
missing object and a lost stream each reach ``health/mocap``.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import runtime_pb2
from tests.support.bus import Bus
from tests.support.procs import Proc

WAIT_S = 20.0
TOL_M = 1e-9
S2 = float(np.sqrt(0.5))
OBJECTS = (f"[{{name: acm1_uav, pose: {{xyz: [1.0, -2.0, 1.5], quat_xyzw: [0, 0, {S2!r}, {S2!r}]}}}}, "
           "{name: arm_tip, trajectory: circle, radius: 0.2}, {name: stranger}]")
MAPPING = ("{acm1_uav: {frame: uav, T_obj_body: {xyz: [0, 0, -0.05]}}, arm_tip: {frame: tip}}")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def emulator(port: int, *sets: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "services.mocap.emulator", "--set", "log_level=WARNING",
            "--set", f"dest_port={port}", "--set", "rate_hz=500",
            *[a for s in sets for a in ("--set", s)]]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    json.loads(p.stdout.readline())
    return p


def fault(h: runtime_pb2.Health, name: str) -> runtime_pb2.Fault | None:
    return next((f for f in h.faults if f.name == name), None)


def active(name: str) -> Callable[[runtime_pb2.Health], bool]:
    return lambda h: bool((f := fault(h, name)) and f.active)


def test_mocap_service_against_the_emulator(bus: Bus, run_service: Callable[..., Proc]) -> None:
    port = free_udp_port()
    svc = run_service("mocap", f"port={port}", f"objects={MAPPING}",
                      "T_world_vicon={xyz: [0.5, 0, 0]}", "stale_after_s=0.5", "max_loss=0.1")
    emu = emulator(port, f"objects={OBJECTS}", "fault_loss=0.4", "fault_hide=[arm_tip]")
    try:
        try:
            msg = bus.wait_for("mocap/pose", FrameTransforms, timeout=WAIT_S)
        except TimeoutError:
            pytest.fail(f"no pose from the service:\n{svc.output()}")
        by = {t.child_frame_id: t for t in msg.transforms}
        assert set(by) == {"uav", "tip"} and {t.parent_frame_id for t in msg.transforms} == {"world"}
        uav = by["uav"]
        # T_world_vicon t + R_vicon_obj (T_obj_body t) + t_vicon_obj, with R = yaw 90 deg
        np.testing.assert_allclose([uav.translation.x, uav.translation.y, uav.translation.z],
                                   [1.5, -2.0, 1.45], atol=TOL_M)
        q = np.array([uav.rotation.x, uav.rotation.y, uav.rotation.z, uav.rotation.w])
        assert abs(abs(q @ [0, 0, S2, S2]) - 1) < 1e-9
        tip = by["tip"]
        assert abs(np.hypot(tip.translation.x - 0.5, tip.translation.y) - 0.2) < 1e-9

        h = bus.wait_for("health/mocap", runtime_pb2.Health,
                         lambda h: h.counters["frames"] > 50, WAIT_S)
        assert h.counters["frames_lost"] == 0 and h.counters["unknown_objects"] > 0
        assert h.state == "running"

        # 40 % packet loss, and the tip object no longer tracked
        emu.send_signal(signal.SIGUSR2)
        h = bus.wait_for("health/mocap", runtime_pb2.Health,
                         lambda h: active("frame_loss")(h) and active("object_lost")(h), WAIT_S)
        assert "arm_tip" in fault(h, "object_lost").detail and h.state == "degraded"
        emu.send_signal(signal.SIGUSR1)                      # mute: the stream is lost
        bus.wait_for("health/mocap", runtime_pb2.Health, active("stream_lost"), WAIT_S)
    finally:
        emu.terminate()
        emu.wait(10)
    assert svc.alive()
