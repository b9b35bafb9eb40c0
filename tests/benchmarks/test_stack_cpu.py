"""benchmarks/stack_cpu.py on deploy/sim.yaml for a few seconds: one JSON object with every
service of the stack, each figure finite and non-negative, the totals and the chart written.
No timing is asserted (the figures are what the machine gives)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from services.cli.compose import load_stack
from tests.support.procs import REPO

FIGURES = ("cpu_pct", "rss_mib", "in_per_s", "out_per_s", "cpu_us_per_msg")


def _ok(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x >= 0


@pytest.mark.slow
@pytest.mark.timeout(300)  # ~25 s warm; a cold numba cache compiles the model's kernels first
def test_stack_cpu_reports_every_service_of_the_sim_stack(tmp_path: Path) -> None:
    png = tmp_path / "cpu.png"
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "stack_cpu.py"),
                          "--stack", "deploy/sim.yaml", "--seconds", "4", "--warmup", "2",
                          "--png", str(png)], cwd=REPO, capture_output=True, text=True,
                         timeout=280)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout)
    names = set(load_stack(REPO / "deploy" / "sim.yaml").services)
    assert set(out["services"]) == names, out["services"].keys()
    for name, svc in out["services"].items():
        bad = {k: svc.get(k) for k in FIGURES if not _ok(svc.get(k))}
        assert not bad, (name, bad, svc)
        assert svc["cpu_pct"] > 0 and svc["rss_mib"] > 0, (name, svc)
    assert all(_ok(out["totals"][k]) for k in FIGURES), out["totals"]
    # every message has a publisher and (the recorder) a reader: both directions flow
    assert out["totals"]["in_per_s"] > 0 and out["totals"]["out_per_s"] > 0, out["totals"]
    assert out["launcher_rc"] == 0 and out["restarted_in_window"] == [], out
    assert _ok(out["loop"]["sense_to_command_ms"]["median"]), out["loop"]
    wall, cpu = out["loop"]["controller_compute_us"], out["loop"]["controller_compute_cpu_us"]
    assert 0 < cpu["median"] <= 1.01 * wall["median"] + 20, out["loop"]  # CPU within the wall
    assert png.stat().st_size > 0
    # nothing of the stack is left behind
    left = [n for n, s in out["services"].items() if psutil.pid_exists(s["pid"])]
    assert not left, left
