"""Hardware-in-the-loop: the force emulator serves the simulated wrench (``sim/truth.wrench_ft``,
or the sim's own force output remapped to ``sim/force/wrench``) over RDT, and the
unchanged force service turns it back into ``force/wrench`` exactly as the sim publishes it."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from schemas import force_pb2, sim_pb2
from tests.support.bus import Bus
from tests.support.procs import Proc

WAIT_S = 20.0
TOL = 2e-6
W_FT = np.array([0.003, -0.002, 0.001, 0.4, -0.1, 2.5])   # [m; f] in ft, as the sim reports it


def ports_of(p: Proc) -> dict[str, int]:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        for line in p.output().splitlines():
            if line.startswith('{"emulator"'):
                return json.loads(line)  # type: ignore[no-any-return]
        time.sleep(0.05)
    pytest.fail(f"emulator printed no ports:\n{p.output()}")


@pytest.mark.parametrize("bus_input", ["truth", "wrench"])
def test_force_service_against_the_simulated_wrench(bus: Bus, run_service: Callable[..., Proc],
                                                    bus_input: str) -> None:
    stop = threading.Event()

    def publish_truth() -> None:
        while not stop.is_set():
            if bus_input == "truth":
                m = sim_pb2.SimTruth()
                w = m.wrench_ft
                topic = "sim/truth"
            else:                      # the sim's force output, remapped to sim/force/wrench
                m = force_pb2.WrenchStamped()
                m.header.frame_id = "ft"
                w = m.wrench
                topic = "sim/force/wrench"
            m.header.stamp_ns = time.monotonic_ns()
            a, li = w.angular, w.linear
            a.x, a.y, a.z, li.x, li.y, li.z = W_FT
            bus.publish(topic, m)
            stop.wait(0.01)

    t = threading.Thread(target=publish_truth, daemon=True)
    t.start()
    try:
        emu = run_service("force.emulator", "source=bus", "rate_hz=1000", f"bus_input={bus_input}")
        ports = ports_of(emu)
        run_service("force", f"rdt_port={ports['rdt_port']}", f"http_port={ports['http_port']}")
        expect = W_FT            # default frame_id ft: what the sim itself publishes

        def close(m: force_pb2.WrenchStamped) -> bool:
            a, li = m.wrench.angular, m.wrench.linear
            return bool(np.allclose([a.x, a.y, a.z, li.x, li.y, li.z], expect, atol=TOL))

        m = bus.wait_for("force/wrench", force_pb2.WrenchStamped, close, WAIT_S)
        assert m.header.frame_id == "ft"
    finally:
        stop.set()
        t.join(2)
