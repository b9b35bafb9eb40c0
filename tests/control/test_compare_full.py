"""Test 3 on the full dynamics (``tdacm experiment compare --plant full``): the same seeded
random initial conditions as the ideal plant's compare, and a short real batch of the three
laws on the UAV + compliant arm + tendon motors through the process pool."""

from __future__ import annotations

import json
import math
from pathlib import Path

from services.cli.experiment import main
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import Scenario


def _ics(base: Scenario, n: int) -> list[tuple[tuple[float, ...], tuple[float, ...], int]]:
    return [(tuple(sc.p0_offset), tuple(sc.rotvec0), sc.seed)
            for sc in scn.random_ic_scenarios(base, n)]


def test_test3_full_is_test3_at_the_envelope_set_point_with_the_same_20_ics() -> None:
    ideal, full = scn.test3(), scn.test3_full()
    assert (full.reference, full.duration, full.p0_offset, full.rotvec0) == (
        ideal.reference, ideal.duration, ideal.p0_offset, ideal.rotvec0)
    assert ideal.force_levels is None  # the paper's 0-5 N sinusoid
    lo, hi = full.force_levels or (0.0, 0.0)
    assert lo == 0.2 and math.isclose(hi, 0.75 * scn.SEED_CHAIN_LIMIT_N)
    a, b = _ics(ideal, 20), _ics(full, 20)
    assert a == b
    assert len(set(a)) == 20  # twenty distinct draws, not one repeated


def test_compare_full_runs_the_three_laws_on_the_full_dynamics(tmp_path: Path) -> None:
    """2 ICs x 3 laws, 1.6 s each (first contact, the impact's bounce, and the push up to the
    sinusoid's start; at 1.2 s the proposed law is mid-bounce on IC 0), on a 2-process pool:
    every run finite, none diverged, in contact at the end, every peak below the chain limit;
    the summary has each law's mean and std over both ICs;
    the ICs are the ideal compare's first two."""
    out = tmp_path / "full"
    assert main(["compare", "--plant", "full", "--duration", "1.6", "--random-ics", "2",
                 "--workers", "2", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["plant"] == "full" and m["scenario"] == "test3_full" and m["workers"] == 2
    assert m["strains"] == ["bend_y", "bend_z"]
    assert [(tuple(ic["p0_offset"]), tuple(ic["rotvec0"]), ic["seed"])
            for ic in m["initial_conditions"]] == _ics(scn.test3(), 2)
    assert len(m["runs"]) == 6
    assert len((out / "runs.jsonl").read_text().splitlines()) == 6
    for r in m["runs"]:
        assert not r["diverged"], r["name"]
        assert r["first_contact_s"] is not None and r["first_contact_s"] < 0.6
        assert 0.2 < r["f_n_final_N"] < scn.SEED_CHAIN_LIMIT_N
        assert r["peak_contact_force_N"] < scn.SEED_CHAIN_LIMIT_N
        assert not r["above_chain_limit"]
        assert math.isfinite(r["e_s_norm_max"]) and r["e_s_norm_max"] < 1.0
        for ch in ("vision", "force"):
            assert all(math.isfinite(v) for v in r[ch]["time"].values())
    assert set(m["random_initial_conditions"]) == set(scn.CONTROLLERS)
    for law, s in m["random_initial_conditions"].items():
        assert (s["n"], s["n_finite"], s["diverged"]) == (2, 2, 0), law
        rows = [r for r in m["runs"] if r["law"] == law]
        v = [r["vision"]["time"]["RMSE"] for r in rows]
        mean = sum(v) / 2
        assert math.isclose(s["vision_rmse_time"][0], mean)
        assert math.isclose(s["vision_rmse_time"][1], abs(v[0] - v[1]) / 2)
