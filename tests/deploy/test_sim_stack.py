"""The README's main job: ``tdacm up deploy/sim.yaml --for N`` runs every service as its own
process, the topics flow, and everything exits 0 leaving no process behind."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import psutil

from services.cli.compose import load_stack
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

STACK = REPO / "deploy" / "sim.yaml"
RUN_S = 20.0
FLOWING = ("camera/image", "camera/info", "vision/lines", "force/wrench", "mocap/pose",
           "vehicle/state", "vehicle/cmd", "arm/state", "arm/cmd", "controller/reference",
           "controller/status", "sim/truth", "clock")


def test_sim_stack_runs_distributed_and_stops_clean(tmp_path: Path) -> None:
    port = free_port()
    env = {"TDACM_PORT": str(port)}
    services = set(load_stack(STACK, env={"TDACM_PORT": str(port)}).services)
    up = Proc(tdacm_argv("up", str(STACK), "--for", str(RUN_S)), env=env, cwd=REPO)
    # one OS process per service, each a direct child of the launcher
    deadline = time.monotonic() + 20
    kids: list[psutil.Process] = []
    while time.monotonic() < deadline:
        kids = psutil.Process(up.pid).children()
        if len(kids) == len(services):
            break
        time.sleep(0.1)
    assert len(kids) == len(services), up.output()
    time.sleep(8.0)  # let the loop close: sim -> vision -> controller -> sim
    res = subprocess.run(tdacm_argv("topics", "--connect", f"tcp/127.0.0.1:{port}", "--json",
                                    "--duration", "3"), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    rates = {r["topic"]: r["rate_hz"] for r in json.loads(res.stdout)}
    missing = [t for t in FLOWING if rates.get(t, 0.0) <= 0.0]
    assert not missing, f"not flowing: {missing}; seen {rates}"
    for name in services:
        assert f"health/{name}" in rates, f"no health from {name}"
    rc = up.wait(RUN_S + 60)
    out = up.output()
    assert rc == 0, out[-3000:]
    assert "all services stopped cleanly" in out
    _gone, alive = psutil.wait_procs(kids, timeout=5)
    assert not alive, [p.pid for p in alive]
