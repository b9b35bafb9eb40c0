"""Test 1 on the full dynamics with the gains tuned there (docs/tuning/full/tuned_gains.json),
beside the hand-set full-dynamics gains' (<law>_full.yaml) figures of
docs/full_dynamics/fullctl_envelope_setpoint.log:

    nice -n 15 .venv/bin/python docs/tuning/test1_tuned.py [--dur 25] [--workers 2]

One JSON line per law (fullctl.py's report: the issue's check on the last 2 s of each phase)."""
# ruff: noqa: E402
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "full_dynamics"))

from services.experiments.run import load_gains
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_STRAINS, run_model


def one(args: tuple[str, dict[str, float], float]) -> dict:
    from fullctl import report  # type: ignore[import-not-found]

    name, gains, dur = args
    sc = scn.test1_full(duration=dur)
    t0 = time.time()
    tr = run_model(scn.full_controller(name, gains=gains), sc, dynamics="full",
                   strains=TENDON_STRAINS)
    return report(f"test1 {name} tuned {sc.name} f_set={sc.force_levels}", tr, time.time() - t0,
                  True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--gains", type=Path, default=HERE / "full" / "tuned_gains.json")
    ap.add_argument("--dur", type=float, default=25.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("laws", nargs="*", default=list(scn.CONTROLLERS))
    a = ap.parse_args()
    gains, _ = load_gains(a.gains)
    jobs = [(n, gains[n], a.dur) for n in a.laws]
    with ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn")) as ex:
        for res in ex.map(one, jobs):
            print(json.dumps(res), flush=True)
