"""Test 1 on the full dynamics over the distributed stack (issue 16, 'What it must show'):
``tdacm up deploy/sim.yaml`` (its default, the compliant plant on the quadratic basis) closes the
loop sim -> vision -> controller -> sim as separate processes over Zenoh, with the reference
inside the capability envelope, and ``tdacm experiment score`` of its recording shows f_n
within 5 % of each set-point, the mean ||e_s|| over both phases' last 2 s <= 0.01 (single
statuses reach about 0.02: 30 Hz features 40 ms late on a moving UAV), and no safety trip,
with the plant and the set-points it ran."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tdacm import buckling
from tests.support.procs import tdacm_argv
from tests.support.sim_stack import run_sim_stack

TEST1_S = 25.0
ATTEMPTS = 3
"""Runs of the stack; the first that meets the bar passes (a loaded 2-core box jitters the
loop delay)."""
SLACK_S = 360.0
"""s of wall time for Test 1's 26 s of sim time: the sim may run well below real time when
the box is shared (its health says so; the loop runs on sim time)."""


@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_full_dynamics_test1_on_the_distributed_stack(tmp_path: Path) -> None:
    f_set = buckling.setpoint("seed_probe")
    tried = []
    for i in range(ATTEMPTS):
        log, trips = run_sim_stack(tmp_path / f"run{i}", TEST1_S + 1.0, "full", slack_s=SLACK_S)
        res = subprocess.run([*tdacm_argv("experiment", "score", str(log))], capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        score = json.loads(res.stdout[res.stdout.index("{"):])
        assert score["plant"] == {"dynamics": "full", "basis": "quadratic"}
        assert score["f_dn_before_N"] == pytest.approx(f_set, rel=1e-6)
        # a run whose scored statuses end early (a stalled controller or recorder on a loaded
        # box) has no 0.5 N phase to score: a failed attempt, reported with its length
        whole = score["duration_s"] >= TEST1_S - 1.0
        if whole:
            assert score["f_dn_after_N"] == pytest.approx(0.5, rel=1e-6)
        if whole and score["acceptance"]["pass"] and not trips:
            return
        tried.append({k: score[k] for k in ("duration_s", "samples", "acceptance",
                                             "f_n_before_N", "f_n_after_N", "f_dn_after_N",
                                             "e_s_norm_max_before", "e_s_norm_max_after",
                                             "impact_peak_N", "safety", "loop_delay_ms")}
                     | {"trips": trips})
    raise AssertionError(f"no run of {ATTEMPTS} met the bar: {tried}")
