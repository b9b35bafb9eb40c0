"""Hardware-in-the-loop: the force emulator serves ``sim/truth.wrench_ft`` over RDT, and the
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


def test_force_service_against_the_simulated_wrench(bus: Bus,
                                                    run_service: Callable[..., Proc]) -> None:
    stop = threading.Event()

    def publish_truth() -> None:
        while not stop.is_set():
            m = sim_pb2.SimTruth()
            m.header.stamp_ns = time.monotonic_ns()
            a, li = m.wrench_ft.angular, m.wrench_ft.linear
            a.x, a.y, a.z, li.x, li.y, li.z = W_FT
            bus.publish("sim/truth", m)
            stop.wait(0.01)

    t = threading.Thread(target=publish_truth, daemon=True)
    t.start()
    try:
        emu = run_service("force.emulator", "source=bus", "rate_hz=1000")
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
