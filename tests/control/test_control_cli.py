"""Smoke runs of each ``tdacm experiment`` command with reduced durations (the full runs are
CLI runs, not tests): each writes a metrics.json with the documented keys."""

from __future__ import annotations

import json
from pathlib import Path

from services.cli.experiment import main


def test_square_smoke(tmp_path: Path) -> None:
    assert main(["square", "--duration", "0.4", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m["results"]) == {"case1", "case2"}
    r = m["results"]["case1"]
    assert {"vision_norm", "vision_elementwise", "force"} <= set(r["metrics"])
    assert {"time", "samples"} <= set(r["metrics"]["force"])
    assert (tmp_path / "square.mcap").stat().st_size > 0
    assert (tmp_path / "square_force.png").stat().st_size > 0


def test_infinity_and_compare_and_tune_smoke(tmp_path: Path) -> None:
    assert main(["infinity", "--duration", "0.3", "--out", str(tmp_path / "inf"), "--no-figures",
                 "--no-mcap"]) == 0
    assert main(["compare", "--duration", "0.3", "--out", str(tmp_path / "cmp"), "--no-figures",
                 "--no-mcap", "--no-robustness"]) == 0
    m = json.loads((tmp_path / "cmp" / "metrics.json").read_text())
    assert set(m["test3"]) == {"printed", "projection"}
    assert set(m["test3"]["printed"]) == {"pd_pi", "cismc", "proposed"}
    assert "paper_consistency" in m and "gains" in m
    # the shipped gains, with the provenance of each law's file
    assert m["gains_source"] == "tdacm/control/gains/*_ideal.yaml"
    assert m["tuning"]["proposed"]["budget"] == 60 and m["tuning"]["pd_pi"]["trials"] == 60
    assert main(["tune", "--budget", "2", "--duration", "0.2", "--out", str(tmp_path / "t")]) == 0
    t = json.loads((tmp_path / "t" / "tuning.json").read_text())
    assert all(len(t["controllers"][c]["history"]) == 2 for c in ("pd_pi", "cismc", "proposed"))
