"""benchmarks/controller_step.py runs (a short run, both clocks) and reports every case."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CASES = (
    "proposed",
    "core_wrench_event",
    "core_wrench_held",
    "core_full_wrench_event",
    "core_full_wrench_mix",
)


@pytest.mark.parametrize("clock", ["wall", "cpu"])
def test_controller_step_reports_every_case(clock: str) -> None:
    r = subprocess.run(
        [sys.executable, "benchmarks/controller_step.py", "--n", "30", "--clock", clock],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["clock"] == clock and out["n"] == 30
    for case in CASES:
        assert 0.0 < out[f"{case}_median_us"] < 1e5, case
    # the worst case recomputes J_t and its inverses at every wrench: dearer than the mix
    assert out["core_full_wrench_event_median_us"] > out["core_full_wrench_mix_median_us"]
    assert "safe" not in out["core_full_modes"]["mix"]
