"""Real-time factor of the coupled UAV + arm + wall model at a 1 ms step, per strain basis.

Scenario: the UAV (velocity inner loop) starts with the tip 0.05 mm into the wall and slides
along it at 5 cm/s while closing in at 5 mm/s, so the tip stays in contact (k_e = 1e4 N/m) for the
whole run; stiff torsion/extension strains active. Compile/warm-up is excluded. Baseline in the same
run: the same kernels interpreted as pure numpy (NUMBA_DISABLE_JIT=1, subprocess), default basis.

    .venv/bin/python benchmarks/sim_rtf.py [--duration 2.0] [--bases constant,linear,quadratic]

Prints one JSON object. RTF = simulated time / wall time (and / process CPU time).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

CODE = r"""
import json, sys, time
import numpy as np
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem, Inputs
basis, T, dt = sys.argv[1], float(sys.argv[2]), 1e-3
S = CoupledSystem(SimParams.preset("seed").with_basis(basis))
u = Inputs(v_w_cmd=np.array([0.05, 0.005, 0.0]))
s0 = S.initial_state(p_w_uav=(0.0, -0.55 + 5e-5, 1.0))
s = s0
for _ in range(20):
    s = S.step(s, u, dt)
s = s0
n = round(T / dt)
contact, samples, cpu, wall, best = 0, 0, 0.0, 0.0, float("inf")
BLOCK = 10
for i0 in range(0, n, BLOCK):
    m = min(BLOCK, n - i0)
    w0, c0 = time.perf_counter(), time.process_time()
    for i in range(m):
        s = S.step(s, u, dt)
    w1, c1 = time.perf_counter(), time.process_time()
    wall, cpu = wall + w1 - w0, cpu + c1 - c0
    if m == BLOCK:
        best = min(best, (w1 - w0) / BLOCK)
    if (i0 // BLOCK) % 10 == 9:
        samples += 1
        contact += S.observe(s).f_n > 0
w0, c0, w1, c1 = 0.0, 0.0, wall, cpu
o = S.observe(s)
print(json.dumps({"basis": basis, "n_q": S.n_q, "nodes": len(S.disc.X), "steps": n,
                  "wall_s": w1 - w0, "cpu_s": c1 - c0, "rtf_wall": n * dt / (w1 - w0),
                  "rtf_cpu": n * dt / (c1 - c0), "us_per_step_cpu": (c1 - c0) / n * 1e6,
                  "rtf_best_block": dt / best, "us_per_step_best_block": best * 1e6,
                  "final_f_n": o.f_n, "tip_contact_fraction": contact / samples}))
"""


def run(basis: str, T: float, nojit: bool = False) -> dict:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1" if nojit else "0"}
    r = subprocess.run([sys.executable, "-c", CODE, basis, str(T)], env=env,
                       capture_output=True, text=True, check=True, timeout=3600)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--bases", default="constant,sections2,linear,quadratic,quadratic2")
    ap.add_argument("--numpy-duration", type=float, default=0.2)
    a = ap.parse_args()
    base = run("constant", a.numpy_duration, nojit=True)
    res = [run(b, a.duration) for b in a.bases.split(",")]
    load = os.getloadavg()[0]
    out = {
        "benchmark": "sim_rtf",
        "dt": 1e-3,
        "duration_s": a.duration,
        "cpu_count": os.cpu_count(),
        "loadavg_1min": load,
        "numpy_baseline": base,
        "bases": res,
        "speedup_numba_vs_numpy_constant": res[0]["rtf_cpu"] / base["rtf_cpu"]
        if res and res[0]["basis"] == "constant" else None,
        "goal": ">= 20x (constant), >= 5x variable strain with <= 1% tip error at 2.5 N",
        "note": "rtf_wall = simulated / wall time; rtf_cpu = simulated / this process's CPU "
                "time; rtf_best_block = from the fastest 10-step block (wall), the timeit-style "
                "estimate for an unloaded core. On a shared, oversubscribed box only the last "
                "two approximate one dedicated core.",
        "timestamp_unix": time.time(),
    }
    print(json.dumps(out, indent=2, default=float))
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
