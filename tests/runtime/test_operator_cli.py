"""``tdacm operator`` and ``tdacm estop`` put the operator's commands on a real bus."""

from __future__ import annotations

import queue
import subprocess

from schemas import safety_pb2
from tests.support.bus import Bus
from tests.support.procs import REPO, tdacm_argv


def test_operator_and_estop_commands_reach_the_bus(zenoh_router: str, bus: Bus) -> None:
    ops = bus.subscribe("operator/cmd", safety_pb2.OperatorCommand)
    stops = bus.subscribe("safety/estop", safety_pb2.EStop)
    res = subprocess.run(tdacm_argv("operator", "reset", "--connect", zenoh_router, "--wait", "0.3"),
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    # no supervisor on this bus: sent, but unconfirmed, and the exit status says so
    assert res.returncode == 1, res.stderr
    assert "no safety/state seen" in res.stdout and "no safety/state came back" in res.stderr
    op = ops.get(timeout=10)
    assert op.action == safety_pb2.OperatorCommand.RESET_SAFETY and op.source.startswith("cli:")
    assert op.header.stamp_ns > 0
    res = subprocess.run(tdacm_argv("estop", "--connect", zenoh_router, "--wait", "0.3",
                                    "--reason", "test"), capture_output=True, text=True,
                         timeout=60, cwd=REPO)
    assert res.returncode == 1, res.stderr
    e = stops.get(timeout=10)
    assert e.engaged and e.reason == "test"
    res = subprocess.run(tdacm_argv("operator", "fly", "--connect", zenoh_router),
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    assert res.returncode == 2 and "invalid choice" in res.stderr
    try:
        ops.get(timeout=0.5)
        ops.get(timeout=0.5)  # repeated (3 by default): the bus gives no receipt
    except queue.Empty as exc:  # pragma: no cover - a failing run says so
        raise AssertionError("the command was not repeated") from exc
