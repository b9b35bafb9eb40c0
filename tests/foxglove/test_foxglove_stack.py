"""``tdacm up deploy/sim.yaml --profile foxglove --profile ros2 --for 30`` (the README's command
with both bridges): a Foxglove protocol client (not the SDK) on the bridge's WebSocket receives
and decodes at least ``MIN_CHANNELS`` channels of the live closed loop, among them every topic
the Test 1 layout draws, the transform tree included; the ROS 2 bridge beside it is checked on
its own side by tests/ros2/test_ros2_stack.py.

The bridge's port is moved off 8765 (``TDACM_FOXGLOVE_PORT``) only because other runs may share
this machine; the deploy file's default is ws://127.0.0.1:8765.
"""

from __future__ import annotations

import signal
import time
from collections import Counter
from pathlib import Path

import pytest

from services.foxglove import layout
from tests.support.foxglove_ws import FoxgloveClient
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

MIN_CHANNELS = 10
RUN_S = 30
START_TIMEOUT_S = 180.0  # the first start compiles the model's kernels
LISTEN_S = 12.0  # after the first message, s of data to collect


@pytest.mark.slow
def test_sim_stack_with_foxglove_profile_decodes_ten_channels(tmp_path: Path) -> None:
    port, ws_port = free_port(), free_port()
    env = {"TDACM_PORT": str(port), "TDACM_FOXGLOVE_PORT": str(ws_port), "TDACM_REC_DIR": str(tmp_path)}
    up = Proc(
        tdacm_argv("up", str(REPO / "deploy" / "sim.yaml"), "--profile", "foxglove", "--profile", "ros2",
                   "--for", str(RUN_S)),
        env=env,
        cwd=REPO,
    )
    decoded: Counter[str] = Counter()
    errors: list[str] = []
    load = None
    try:
        client = None
        deadline = time.monotonic() + START_TIMEOUT_S
        while client is None:
            try:
                client = FoxgloveClient(f"ws://127.0.0.1:{ws_port}", timeout_s=2.0)
            except OSError:
                assert time.monotonic() < deadline and up.alive(), up.output()[-3000:]
                time.sleep(0.5)
        client.pump(1.0)  # the advertisements
        first = time.monotonic() + 60.0
        end = None
        while end is None or time.monotonic() < end:
            assert time.monotonic() < first or end is not None, "no data in 60 s"
            client.subscribe_new()  # a topic's channel appears with its first sample
            d = client.poll(0.5)
            if d is None:
                continue
            end = end or time.monotonic() + LISTEN_S
            try:
                m = d.decode()
                decoded[d.channel.topic] += 1
                if d.channel.topic == "health/foxglove":
                    load = m.loop_load  # type: ignore[attr-defined]
            except Exception as exc:
                errors.append(f"{d.channel.topic}: {exc}")
        client.close()
    finally:
        up.signal(signal.SIGTERM)
        rc = up.wait(60)
    print(f"decoded per channel in {LISTEN_S:g} s: {dict(sorted(decoded.items()))}")
    print(f"bridge loop load {load}")
    assert rc == 0, up.output()[-3000:]  # every service, the bridge included, stopped clean
    assert errors == []
    assert len(decoded) >= MIN_CHANNELS, decoded
    drawn = set().union(*layout.topics(layout.load()).values())
    # the Publish buttons' topics flow only when someone presses them
    assert drawn - {"safety/estop", "operator/cmd"} <= set(decoded), drawn - set(decoded)
