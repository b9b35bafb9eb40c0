"""The tuning cost's parts for the hand-set and the tuned gains on the full dynamics' tuning
scenario (vision RMSE / 0.01, force RMSE / 0.1 N, the peak penalty; tdacm.experiments.tune):

    nice -n 15 .venv/bin/python docs/tuning/breakdown.py [--gains docs/tuning/full/tuned_gains.json]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from services.experiments.run import load_gains
from tdacm import metrics as met
from tdacm.experiments import scenarios as scn
from tdacm.experiments import tune as tun
from tdacm.experiments.compliant import TENDON_STRAINS, run_model


def parts(args: tuple[str, str, dict[str, float], float]) -> dict:
    name, which, gains, dur = args
    sc = tun.default_scenario("full", dur)
    tr = run_model(scn.full_controller(name, gains=gains), sc, dynamics="full",
                   strains=TENDON_STRAINS)
    v = met.scalar_metrics(tr.t, tr.e_s_norm, "time").RMSE / tun.VISION_SCALE
    f = met.scalar_metrics(tr.t, tr.e_f, "time").RMSE / tun.FORCE_SCALE_N
    peak = float(np.max(tr.f_n))
    return {"law": name, "gains": which, "cost": tun.cost(tr, scn.SEED_CHAIN_LIMIT_N),
            "vision": round(v, 3), "force": round(f, 3), "peak_N": round(peak, 3),
            "penalty": round(10.0 * max(0.0, peak - scn.SEED_CHAIN_LIMIT_N), 3),
            "diverged": bool(tr.diverged)}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--gains", type=Path, default=Path(__file__).parent / "full" / "tuned_gains.json")
    ap.add_argument("--dur", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    tuned, _ = load_gains(a.gains)
    jobs = [(n, w, g, a.dur) for n in tuned
            for w, g in (("hand", tun.hand_gains(n, "full")), ("tuned", tuned[n]))]
    with ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn")) as ex:
        for r in ex.map(parts, jobs):
            print(json.dumps(r), flush=True)
