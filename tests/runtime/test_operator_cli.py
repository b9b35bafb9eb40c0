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


def test_a_command_is_judged_on_the_topic_that_shows_it(zenoh_router: str, bus: Bus) -> None:
    """The vehicle's actions are confirmed on vehicle/state, start and stop on
    controller/status: 0 when the last message after the command shows it taken, 3 when it
    shows the opposite (the sim's vehicle is always armed: a disarm does not take), 1 when
    nothing came back on that topic (no controller here)."""
    import threading
    import time

    from schemas import vehicle_pb2

    stop = threading.Event()

    def vehicle() -> None:  # what the sim publishes: armed, offboard, mode SIM
        pub = bus.publisher("vehicle/state", vehicle_pb2.VehicleState)
        while not stop.is_set():
            m = vehicle_pb2.VehicleState(mode="SIM", armed=True, offboard=True, link_ok=True)
            m.header.stamp_ns = time.time_ns()
            pub.put(m)
            time.sleep(0.02)

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    try:
        def op(action: str) -> subprocess.CompletedProcess[str]:
            return subprocess.run(tdacm_argv("operator", action, "--connect", zenoh_router,
                                             "--wait", "0.5"),
                                  capture_output=True, text=True, timeout=60, cwd=REPO)

        assert op("arm").returncode == 0
        assert op("offboard").returncode == 0
        res = op("disarm")
        assert res.returncode == 3 and "expected disarmed" in res.stderr, res.stderr
        res = op("land")
        assert res.returncode == 3 and "landing mode" in res.stderr, res.stderr
        res = op("start")
        assert res.returncode == 1 and "no controller/status came back" in res.stderr, res.stderr
    finally:
        stop.set()
        t.join()
