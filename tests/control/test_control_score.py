"""Scoring a logged run (MCAP) gives the in-process Test 1 numbers: the path the distributed
stack's metrics take (sim/truth + controller/status + controller/reference)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from services.experiments.mcap_log import write_trace
from services.experiments.score import score_log
from tdacm import metrics as met
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import run

DECIMATION_TOL = 0.02
"""Relative difference allowed between 1 kHz arrays and the 10 ms-decimated log."""


def test_score_of_a_log_matches_the_arrays(tmp_path: Path) -> None:
    sc = replace(scn.test1("case1", duration=1.0), force_switch_time=0.5)
    tr = run(scn.make_controller("pd_pi", {"K_p": 4.0, "K_pf": 30.0, "K_if": 30.0},
                                 projection=True), sc)
    log = write_trace(tmp_path / "run.mcap", {"case1": tr}, "pd_pi", decimate=10)
    got = score_log(log, t_switch=0.5)
    ref = met.test1_metrics(tr.t, tr.E_s, tr.f_n, tr.f_dn, t_switch=0.5)
    assert got["samples"] > 90
    for k in ("f_n_before_N", "f_n_after_N"):
        assert got[k] == pytest.approx(ref[k], rel=DECIMATION_TOL)
    assert got["force_rmse_time_N"] == pytest.approx(ref["force_rmse_time_N"], rel=0.2)
    assert np.isfinite(got["vision_rmse_time"])
