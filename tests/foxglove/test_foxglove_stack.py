"""``tdacm up deploy/sim.yaml --profile foxglove --profile ros2 --for 30`` (the README's command
with both bridges; one run for this test and tests/ros2/test_ros2_stack.py,
tests/support/bridges_stack.py): a Foxglove protocol client (not the SDK) on the bridge's
WebSocket receives and decodes at least ``MIN_CHANNELS`` channels of the live closed loop,
among them every topic the Test 1 layout draws, the transform tree included; the ROS 2 bridge
beside it is checked on its own side by tests/ros2/test_ros2_stack.py."""

from __future__ import annotations

import pytest

from services.foxglove import layout
from tests.support.bridges_stack import LISTEN_S, BridgesRun

MIN_CHANNELS = 10


@pytest.mark.slow
def test_sim_stack_with_foxglove_profile_decodes_ten_channels(bridges_stack: BridgesRun) -> None:
    run = bridges_stack
    decoded = run.decoded
    print(f"decoded per channel in {LISTEN_S:g} s: {dict(sorted(decoded.items()))}")
    print(f"bridge loop load {run.loop_load}")
    assert run.rc == 0, run.output[-3000:]  # every service, the bridge included, stopped clean
    assert run.errors == []
    assert len(decoded) >= MIN_CHANNELS, decoded
    drawn = set().union(*layout.topics(layout.load()).values())
    # the Publish buttons' topics flow only when someone presses them
    assert drawn - {"safety/estop", "operator/cmd"} <= set(decoded), drawn - set(decoded)
