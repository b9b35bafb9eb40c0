"""Real-time factor of the coupled UAV + arm + wall model at a 1 ms step, per strain basis.

Scenario: the UAV (velocity inner loop) starts with the tip 0.05 mm into the wall and slides
along it at 5 cm/s while closing in at 5 mm/s, so the tip stays in contact (k_e = 1e4 N/m) for the
whole run; stiff torsion/extension strains active. Compile/warm-up is excluded. Baseline in the same
run: the same kernels interpreted as pure numpy (NUMBA_DISABLE_JIT=1, subprocess), default basis.

    .venv/bin/python benchmarks/sim_rtf.py [--duration 2.0] [--bases constant,linear,quadratic]

Prints one JSON object. RTF = simulated time / wall time (and / process CPU time).

``plant``: the same per basis for what the sim service steps with ``dynamics: full`` — the
tendon motors (four ODrive axis models under strain-rate commands, tdacm.actuators) and the
UAV's inner loops around the model, on the sim's preset (seed_probe, probe 0.05 mm into the
wall), the command applied every step as the service does.

``--stack S``: the sim's real-time margin inside the stack. ``tdacm up deploy/sim.yaml`` runs
for S s on a free port (TDACM_SIM_DYNAMICS from ``--dynamics``, default full, and the baseline
``--dynamics kinematic`` in the same run with ``--stack-baseline``); it reports the sim's own
real-time factor from ``sim/truth`` (median, 10th percentile), the wall time the stack took to
cover the sim time, and each service's CPU (cores, user + system, from /proc) while it ran.
``rtf_margin`` is the median RTF over 1: above 1 the sim keeps up with time to spare.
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


PLANT_CODE = r"""
import json, sys, time
import numpy as np
from tdacm.actuators import ActuatedPlant
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem
basis, T, dt = sys.argv[1], float(sys.argv[2]), 1e-3
p = SimParams.preset("seed_probe")
p = p if basis == "preset" else p.with_basis(basis)
S = CoupledSystem(p)
pl = ActuatedPlant(S)
# the probe's contact point 0.05 mm into the wall (the preset's contact_offset, straight arm)
s0 = pl.initial(p_w_uav=(0.0, 0.0, 1.0), yaw=np.pi / 2)
gap = S.observe(s0.model).p
ps = pl.initial(p_w_uav=(0.0, -gap + 5e-5 + 0.0, 1.0), yaw=np.pi / 2)
v = np.array([0.05, 0.005, 0.0])
qd = np.zeros(S.n_q)
for _ in range(20):
    ps = pl.step(pl.command(ps, "strain_rate", qd, dt), v, 0.0, dt)
n = round(T / dt)
c0, w0 = time.process_time(), time.perf_counter()
for _ in range(n):
    ps = pl.step(pl.command(ps, "strain_rate", qd, dt), v, 0.0, dt)
c1, w1 = time.process_time(), time.perf_counter()
print(json.dumps({"basis": basis, "n_q": S.n_q, "steps": n, "rtf_wall": n * dt / (w1 - w0),
                  "rtf_cpu": n * dt / (c1 - c0), "us_per_step_cpu": (c1 - c0) / n * 1e6,
                  "final_f_n": S.observe(ps.model).f_n}))
"""


def run_plant(basis: str, T: float) -> dict:
    r = subprocess.run([sys.executable, "-c", PLANT_CODE, basis, str(T)], capture_output=True,
                       text=True, check=True, timeout=3600)
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_stack(seconds: float, dynamics: str) -> dict:
    """``tdacm up deploy/sim.yaml`` for ``seconds`` s of wall time after the sim runs."""
    import tempfile
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo))
    from benchmarks.stackrun import StackRun, cpu_delta_s, cpu_s, tree
    from services.experiments.score import read_log
    from tests.support.procs import free_port

    with tempfile.TemporaryDirectory() as tmp:
        env = {"TDACM_PORT": str(free_port()), "TDACM_REC_DIR": tmp,
               "TDACM_SIM_DYNAMICS": dynamics}
        run = StackRun.start(repo / "deploy" / "sim.yaml", env, seconds + 240)
        try:
            run.wait_for_line("tdacm.sim: running", 240)
            trees = {n: tree(pid) for n, pid in run.pids().items()}
            c0, w0 = {n: cpu_s(t) for n, t in trees.items()}, time.perf_counter()
            time.sleep(seconds)
            c1, w1 = {n: cpu_s(t) for n, t in trees.items()}, time.perf_counter()
        finally:
            run.stop()
        mcap = sorted(Path(tmp).glob("sim_*.mcap"))[-1]
        truth = read_log(mcap)["truth"]
    rtf = np.array([m.real_time_factor for m in truth if m.real_time_factor > 0])
    stamps = sorted(m.header.stamp_ns for m in truth)
    cores = {n: round(cpu_delta_s(c0[n], c1[n]) / (w1 - w0), 3) for n in c1}
    med = float(np.median(rtf)) if rtf.size else 0.0
    return {"dynamics": dynamics, "basis": truth[-1].basis or "the preset's",
            "wall_s": round(w1 - w0, 1), "sim_time_s": round((stamps[-1] - stamps[0]) * 1e-9, 2),
            "rtf_median": round(med, 3),
            "rtf_p10": round(float(np.percentile(rtf, 10)), 3) if rtf.size else 0.0,
            "rtf_margin": round(med, 3), "cores_per_service": cores,
            "cores_total": round(sum(cores.values()), 3)}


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
    ap.add_argument("--plant-bases", default="preset,quadratic",
                    help="bases of the actuated plant (preset: seed_probe's constant section)")
    ap.add_argument("--stack", type=float, default=0.0, metavar="S",
                    help="also run deploy/sim.yaml for S s and report the sim's RTF in it")
    ap.add_argument("--dynamics", default="full", choices=("full", "kinematic"))
    ap.add_argument("--stack-baseline", action="store_true",
                    help="with --stack: the kinematic stack too, in the same run")
    ap.add_argument("--only-stack", action="store_true")
    a = ap.parse_args()
    load = os.getloadavg()[0]
    if a.only_stack:
        stacks = [run_stack(a.stack, a.dynamics)]
        if a.stack_baseline:
            stacks.append(run_stack(a.stack, "kinematic"))
        print(json.dumps({"benchmark": "sim_rtf", "cpu_count": os.cpu_count(),
                          "loadavg_1min": load, "stack": stacks}, indent=2))
        return 0
    base = run("constant", a.numpy_duration, nojit=True)
    res = [run(b, a.duration) for b in a.bases.split(",")]
    plant = [run_plant(b, a.duration) for b in a.plant_bases.split(",") if b]
    stacks = []
    if a.stack > 0:
        stacks.append(run_stack(a.stack, a.dynamics))
        if a.stack_baseline:
            stacks.append(run_stack(a.stack, "kinematic"))
    out = {
        "benchmark": "sim_rtf",
        "dt": 1e-3,
        "duration_s": a.duration,
        "cpu_count": os.cpu_count(),
        "loadavg_1min": load,
        "numpy_baseline": base,
        "bases": res,
        "plant": plant,
        "plant_vs_model_quadratic": next(
            (q["us_per_step_cpu"] / m["us_per_step_cpu"] for q in plant for m in res
             if q["basis"] == m["basis"] == "quadratic"), None),
        "stack": stacks,
        "speedup_numba_vs_numpy_constant": res[0]["rtf_cpu"] / base["rtf_cpu"]
        if res and res[0]["basis"] == "constant" else None,
        "goal": ">= 40x constant strain, >= 10x the full plant (tendon motors and the UAV), "
                "in-process (issue 18); >= 5x variable strain with <= 1% tip error at 2.5 N",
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
