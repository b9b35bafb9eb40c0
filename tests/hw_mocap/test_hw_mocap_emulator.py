"""The Vicon emulator in its own process, received on a real loopback UDP socket.

Packet loss and a muted stream are checked through the mocap service (test_hw_mocap_service).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import numpy as np

from tdacm.devices import vicon


def run(port: int, *sets: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "services.mocap.emulator", "--set", "log_level=WARNING",
            "--set", f"dest_port={port}", *[a for s in sets for a in ("--set", s)]]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    assert json.loads(p.stdout.readline())["dest_port"] == port
    return p


def test_named_objects_in_mm_and_rad() -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    port = sock.getsockname()[1]
    objects = ("[{name: acm1_uav, pose: {xyz: [1.0, -2.0, 1.5], quat_xyzw: [0, 0, 0.7071068, "
               "0.7071068]}}, {name: wall, trajectory: circle, radius: 0.25}]")
    p = run(port, f"objects={objects}", "rate_hz=200")
    try:
        frames = [vicon.unpack_frame(sock.recv(2048)) for _ in range(20)]
    finally:
        p.terminate()
        p.wait(10)
    nums = [f.frame_number for f in frames]
    assert nums == list(range(nums[0], nums[0] + 20))
    uav, wall = frames[-1].objects
    assert (uav.name, wall.name) == ("acm1_uav", "wall")
    np.testing.assert_allclose(uav.translation_mm, (1000.0, -2000.0, 1500.0), atol=1e-6)
    np.testing.assert_allclose(uav.rotation_rad, (0.0, 0.0, np.pi / 2), atol=1e-6)
    assert abs(np.hypot(*wall.translation_mm[:2]) - 250.0) < 1e-6

    sock.close()
