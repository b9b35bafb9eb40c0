"""Tip accuracy of the model per strain basis: statics vs an independent Cosserat BVP, and the
1 ms implicit step vs a 0.1 ms reference in the wall-push scenario.

    .venv/bin/python benchmarks/model_accuracy.py [--bases ...] [--no-dynamic]

Prints one JSON object. Errors are |tip - tip_ref| / |tip_ref - straight tip| (relative to
the deflection) and in metres.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

from tdacm.model.params import SimParams
from tdacm.model.statics import solve_statics
from tdacm.model.system import CoupledSystem, Inputs

LOADS = (0.1, 0.5, 2.5)


def _ref():
    path = Path(__file__).resolve().parents[1] / "tests" / "model" / "cosserat_ref.py"
    spec = importlib.util.spec_from_file_location("cosserat_ref_bench", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _push_tips(basis: str, dt: float, T: float = 1.2) -> np.ndarray:
    S = CoupledSystem(SimParams.preset("seed").with_basis(basis))
    s = S.initial_state(p_w_uav=(0.0, -0.6, 1.0))
    u = Inputs(v_w_cmd=np.array([0.0, 0.15, 0.0]))
    out = []
    k = round(0.01 / dt)
    for i in range(round(T / dt)):
        s = S.step(s, u, dt)
        if (i + 1) % k == 0:
            out.append(S.pose(s, "tip")[:3, 3])
    return np.array(out)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bases", default="constant,sections2,sections3,linear,quadratic,quadratic2")
    ap.add_argument("--no-dynamic", action="store_true")
    a = ap.parse_args()
    arm = SimParams.preset("seed").arm
    t0 = time.perf_counter()
    tips_ref = _ref().cantilever_tip(arm.length, arm.EI, arm.shear_modulus * 2 * arm.I,
                                     arm.young * arm.area,
                                     [np.array([0.0, 0.0, -F]) for F in LOADS])
    t_ref = time.perf_counter() - t0
    straight = np.array([arm.length, 0.0, 0.0])
    rows = []
    for b in a.bases.split(","):
        S = CoupledSystem(SimParams.preset("seed").with_basis(b), fixed_base=True)
        row = {"basis": b, "n_q": S.n_q, "static": []}
        for F, ref in zip(LOADS, tips_ref, strict=True):
            t1 = time.perf_counter()
            r = solve_statics(S, W_tip=(0, 0, 0, 0, 0, -F), gravity=False, contact=False)
            e = float(np.linalg.norm(r.T_base_tip[:3, 3] - ref))
            row["static"].append({"F_N": F, "tip_err_m": e,
                                  "tip_err_rel_deflection": e / np.linalg.norm(ref - straight),
                                  "solve_s": time.perf_counter() - t1})
        if not a.no_dynamic:
            c, f = _push_tips(b, 1e-3), _push_tips(b, 1e-4)
            d = np.linalg.norm(c - f, axis=1)
            row["dynamic_1ms_vs_0p1ms"] = {"max_tip_err_m": float(d.max()),
                                           "mean_tip_err_m": float(d.mean())}
        rows.append(row)
    print(json.dumps({"benchmark": "model_accuracy", "rod": "seed (E 50 GPa, r 1 mm, L 0.4 m)",
                      "reference": "Cosserat BVP (scipy solve_bvp, extensible, dead tip load)",
                      "reference_tips_m": [t.tolist() for t in tips_ref],
                      "reference_s": t_ref, "bases": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
