"""benchmarks/codec.py runs (a short run), finds every codec case bit-identical to its raw
protobuf baseline, and reports a ratio for each (no timing threshold: that is the figure)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CASES = ("wrench_decode_vector", "wrench_decode_typed", "wrench_encode", "vehicle_cmd_encode",
         "arm_cmd_encode")


def test_codec_benchmark_reports_every_case_as_a_ratio() -> None:
    r = subprocess.run(
        [sys.executable, "benchmarks/codec.py", "--n", "50", "--repeat", "3"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
        timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["bit_identical"] is True and (out["n"], out["repeat"]) == (50, 3)
    for case in CASES:
        c = out[case]
        assert c["baseline"].endswith("_raw"), case
        assert abs(c["ratio"] - c["median_us"] / c["baseline_median_us"]) < 0.01, case
        assert 0.0 < c["median_us"] < 1e4, case
