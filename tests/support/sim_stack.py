"""Run ``tdacm up deploy/sim.yaml`` until the sim has covered a given sim time (Test 1 and the
full-dynamics Test 1 on the distributed stack)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from schemas import sim_pb2
from tests.support.bus import Bus
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

START_TIMEOUT_S = 180.0
"""s: the first start compiles the model's kernels."""


def run_sim_stack(out: Path, sim_s: float, dynamics: str, *, slack_s: float = 120.0,
                  extra_env: dict[str, str] | None = None) -> tuple[Path, list[str]]:
    """``tdacm up deploy/sim.yaml`` with ``TDACM_SIM_DYNAMICS=dynamics`` until ``sim/truth``
    has covered ``sim_s`` s of sim time; returns its recording and the supervisor's trips (its
    latched log lines). ``slack_s``: wall time allowed beyond the start for the sim time to
    pass (the sim may run slower than real time on a loaded box)."""
    out.mkdir(parents=True)
    port = free_port()
    env = {"TDACM_PORT": str(port), "TDACM_REC_DIR": str(out), "TDACM_SIM_DYNAMICS": dynamics,
           **(extra_env or {})}
    up = Proc(tdacm_argv("up", str(REPO / "deploy" / "sim.yaml"), "--for", "1200"), env=env,
              cwd=REPO)
    try:
        bus = None
        deadline = time.monotonic() + START_TIMEOUT_S
        while bus is None:
            try:
                bus = Bus(f"tcp/127.0.0.1:{port}")
            except Exception:
                assert time.monotonic() < deadline and up.alive(), up.output()[-3000:]
                time.sleep(0.5)
        truth = bus.subscribe("sim/truth", sim_pb2.SimTruth)
        t0 = None
        while True:
            assert time.monotonic() < deadline + slack_s and up.alive(), up.output()[-3000:]
            try:
                m = truth.get(timeout=1.0)
            except Exception:
                continue
            t0 = m.header.stamp_ns if t0 is None else t0
            if (m.header.stamp_ns - t0) * 1e-9 > sim_s:
                break
        bus.close()
    finally:
        up.signal(signal.SIGTERM)
        rc = up.wait(60)
    assert rc == 0, up.output()[-3000:]
    (log,) = out.glob("sim_*.mcap")
    return log, [ln for ln in up.output().splitlines() if "(latched)" in ln]
