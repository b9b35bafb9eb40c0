"""The README's main job: ``tdacm up deploy/sim.yaml --for N`` runs every service as its own
process, the topics flow, and everything exits 0 leaving no process behind. The same holds for
the hardware-in-the-loop stack, where the loop closes through the device protocols."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from services.cli.compose import load_stack
from services.runtime.logfile import LogFile
from services.runtime.provenance import recorded_services
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

RUN_S = 120.0       # upper bound; the test stops the stack (SIGTERM) once everything flows
FLOW_TIMEOUT_S = 90.0
FLOWING = ("camera/image", "camera/info", "vision/lines", "force/wrench", "mocap/pose",
           "vehicle/state", "vehicle/cmd", "arm/state", "arm/cmd", "controller/reference",
           "controller/status", "sim/truth", "clock", "tf/frames")


HIL_PORTS = ("TDACM_RDT_PORT", "TDACM_RDT_TCP_PORT", "TDACM_FT_HTTP_PORT", "TDACM_VICON_PORT",
             "TDACM_CAN_PORT", "TDACM_MAVLINK_PORT", "TDACM_MJPEG_PORT")


def check_foreign_client(endpoint: str, tmp_path: Path, topics: set[str]) -> None:
    """A client compiled from schemas/*.proto alone decodes every live topic."""
    res = subprocess.run([sys.executable, "-I", str(REPO / "tests" / "deploy" / "foreign_client.py"),
                          str(tmp_path / "client"), endpoint, str(REPO)],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["errors"] == [] and report["project_modules"] == []
    assert topics <= set(report["decoded"]), topics - set(report["decoded"])


@pytest.mark.parametrize("stack_name, extra", [
    ("sim.yaml", ()),
    ("hil.yaml", ("hil/arm/cmd", "hil/vehicle/cmd")),
])
def test_stack_runs_distributed_and_stops_clean(stack_name: str, extra: tuple[str, ...],
                                                tmp_path: Path) -> None:
    STACK = REPO / "deploy" / stack_name
    port = free_port()
    env = {"TDACM_PORT": str(port), "TDACM_REC_DIR": str(tmp_path / "runs")}
    env.update({k: str(free_port()) for k in HIL_PORTS})  # device links on free loopback ports
    services = set(load_stack(STACK, env=env).services)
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
    # let the loop close (sim -> vision -> controller -> sim); a loaded box may take a while
    deadline = time.monotonic() + FLOW_TIMEOUT_S
    while True:
        res = subprocess.run(tdacm_argv("topics", "--connect", f"tcp/127.0.0.1:{port}", "--json",
                                        "--duration", "2"), capture_output=True, text=True,
                             timeout=60)
        assert res.returncode in (0, 1), res.stderr  # 1: no topic yet
        rates = {r["topic"]: r["rate_hz"] for r in json.loads(res.stdout)}
        missing = [t for t in (*FLOWING, *extra) if rates.get(t, 0.0) <= 0.0]
        missing += [f"health/{n}" for n in services
                    if not n.endswith("_emulator") and f"health/{n}" not in rates]
        if not missing or time.monotonic() > deadline:
            break
    assert not missing, f"not flowing: {missing}; seen {rates}\n{up.output()[-3000:]}"
    if stack_name == "sim.yaml":
        check_foreign_client(f"tcp/127.0.0.1:{port}", tmp_path, set(rates))
    up.signal(signal.SIGTERM)
    rc = up.wait(60)
    out = up.output()
    assert rc == 0, out[-3000:]
    assert "all services stopped cleanly" in out
    _gone, alive = psutil.wait_procs(kids, timeout=5)
    assert not alive, [p.pid for p in alive]
    if stack_name == "sim.yaml":
        check_self_describing(tmp_path / "runs", services)


def check_self_describing(runs: Path, services: set[str]) -> None:
    """The stack's recording holds one settings record per service (issue 20, item 6), and
    ``tdacm resim RUN.mcap`` re-runs the controller from it with no ``--config``."""
    (log,) = runs.glob("*.mcap")
    recs = recorded_services(LogFile(log).read_metadata())
    assert set(recs) == services, (sorted(recs), sorted(services))
    for name, r in recs.items():
        assert r["service"] and r["git_revision"] and r["tdacm_version"], name
    res = subprocess.run(tdacm_argv("resim", str(log), "--json"), capture_output=True, text=True,
                         timeout=300, cwd=REPO)
    assert res.returncode in (0, 1), res.stderr
    rep = json.loads(res.stdout)
    assert rep["settings"].startswith("recorded (tdacm.settings.controller)"), rep["settings"]
    assert rep["inputs_fed"] > 0 and all(t["matched"] > 0 for t in rep["topics"].values()), rep
