"""Test 2 on the full dynamics over the distributed stack (docs/full_dynamics.md).

    .venv/bin/python docs/full_dynamics/test2_stack.py OUT_DIR

``tdacm up deploy/sim.yaml`` with TDACM_SCENARIO=infinity (the lemniscate, f_dn a sinusoid
between 0.2 N and 0.75 x the chain limit) until ``sim/truth`` has covered 26 s of sim time;
then, from the recording, f_n against f_dn (RMS error, range, the fraction of samples in
contact) and ||e_s|| per window, and the supervisor's trips. Prints one JSON object.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from services.experiments.score import read_log
from tests.support.sim_stack import run_sim_stack

SIM_S = 26.0
WINDOWS = ((2.0, 26.0), (5.0, 26.0), (20.0, 26.0))
"""s of sim time: after the first contact, after the approach transient, the last 6 s."""


def _t(msgs: list, t0: int) -> np.ndarray:
    return np.array([m.header.stamp_ns - t0 for m in msgs], dtype=float) * 1e-9


def main(out: Path) -> dict:
    log, trips = run_sim_stack(out, SIM_S, "full", slack_s=360.0,
                               extra_env={"TDACM_SCENARIO": "infinity"})
    m = read_log(log, "")
    truth = sorted(m["truth"], key=lambda x: x.header.stamp_ns)
    t0 = truth[0].header.stamp_ns
    t, f_n = _t(truth, t0), np.array([x.normal_force for x in truth])
    ref = sorted(m["reference"], key=lambda x: x.header.stamp_ns)
    f_dn = np.interp(t, _t(ref, t0), [x.f_dn for x in ref])
    st = sorted((x for x in m["status"] if len(x.e_s)), key=lambda x: x.header.stamp_ns)
    t_s, e_s = _t(st, t0), np.array([np.linalg.norm(x.e_s) for x in st])
    res: dict = {"log": str(log), "trips": trips, "sim_s": float(t[-1]),
                 "plant": {"dynamics": truth[-1].dynamics, "basis": truth[-1].basis},
                 "f_dn_range_N": [float(f_dn.min()), float(f_dn.max())]}
    for a, b in WINDOWS:
        w, ws = (t >= a) & (t < b), (t_s >= a) & (t_s < b)
        res[f"{a:g}-{b:g}s"] = {
            "force_rmse_N": float(np.sqrt(np.mean((f_n[w] - f_dn[w]) ** 2))),
            "f_n_min_N": float(f_n[w].min()), "f_n_max_N": float(f_n[w].max()),
            "in_contact_frac": float(np.mean(f_n[w] > 0.01)),
            "e_s_mean": float(e_s[ws].mean()), "e_s_max": float(e_s[ws].max())}
    return res


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1])), indent=1))
