"""Test 1 and Test 2 on the full dynamics with the compliant-plant law option
(docs/full_dynamics.md, section of 2026-12-22). One simulation at a time:

    .venv/bin/python docs/full_dynamics/fullctl.py test1 proposed pd_pi cismc     # ~2-3 min each
    .venv/bin/python docs/full_dynamics/fullctl.py test1 pd_pi --printed          # option off
    .venv/bin/python docs/full_dynamics/fullctl.py test2 proposed
    .venv/bin/python docs/full_dynamics/fullctl.py explore pd_pi_slow_I --dur 14 --hold

The laws come from ``scenarios.full_controller`` (gains ``scenarios.full_gains``, tdacm/control/gains/<law>_full.yaml), the
scenarios from ``scenarios.test1_full`` / ``test2_full`` (set-point 0.75 x the chain limit,
``--f`` to override). Prints mean f_n [min, max] and mean ||e_s|| per 1 s window, then a JSON
line; for Test 1 the issue's check on the last 2 s of each phase (f_n within 5 %, ||e_s|| <=
0.01 at every sample, the view kept).
"""
# ruff: noqa: E501, UP031
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from typing import Any

import numpy as np

from tdacm.control.compliant import CompliantParams
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_STRAINS, run_model

# exploration (the doc's "what else was tried"): PD/PI with a 5x smaller force integral, and
# the rate action on the yaw and bending rates
_PD = scn.full_gains("pd_pi")
_SLOW = {**_PD.gains, "K_if": 0.5}
EXPLORE: dict[str, dict[str, Any]] = {
    "pd_pi_slow_I": dict(gains=_SLOW, compliant=CompliantParams.for_uav_arm(2)),
    "pd_pi_slow_I_rate2": dict(gains=_SLOW, compliant=CompliantParams.for_uav_arm(2, 2.0, 2.0)),
    "pd_pi_yaw_rate1": dict(gains=_PD.gains,
                            compliant=CompliantParams.for_uav_arm(2, yaw_gain=1.0)),
}


def controller(kind: str, name: str, printed: bool, rate: tuple[float, float, float] | None = None,
               null: bool = False, n_arm: int = 2):
    if rate is not None:  # the rate action (yaw, bending, UAV velocity), direct or null-space
        return scn.full_controller(name, compliant=CompliantParams.for_uav_arm(
            n_arm, yaw_gain=rate[0], arm_gain=rate[1], uav_gain=rate[2], null_space=null))
    if kind == "explore":
        cfg = EXPLORE[name]
        return scn.make_controller("pd_pi", cfg["gains"], projection=True, k_e_hat=_PD.k_e_hat,
                                   damping=scn.full_controller("pd_pi").params.damping,
                                   compliant=cfg["compliant"])
    return scn.full_controller(name, option=not printed)


def report(key: str, tr, wall: float, test1: bool) -> dict:
    t = tr.t
    end = float(t[np.argmax(tr.e_s_norm >= 1.0)]) if tr.diverged else float(t[-1])
    print(f"{key}: diverged {tr.diverged} t_end {end:.2f} peak {np.nanmax(tr.f_n):.3f} N wall {wall:.0f} s", flush=True)
    for a in np.arange(0.0, float(t[-1]), 1.0):
        m = (t >= a) & (t < a + 1.0) & (t <= end)
        if m.any():
            print("  %5.1f f=%.3f [%.3f, %.3f] f_d=%.2f es=%.4f" % (a, tr.f_n[m].mean(), tr.f_n[m].min(), tr.f_n[m].max(), tr.f_dn[m].mean(), np.nanmean(tr.e_s_norm[m])), flush=True)
    res: dict = {"run": key, "diverged": bool(tr.diverged), "t_end": end,
                 "peak_N": round(float(np.nanmax(tr.f_n)), 4)}
    if test1 and t[-1] >= 25.0:
        for ph, (a, b) in {"phase1": (15.0, 17.0), "phase2": (23.0, 25.0)}.items():
            ss = scn.steady_state(tr, a, b)
            ok = ss["force_rel_error"] <= 0.05 and ss["e_s_norm_max"] <= 0.01 and not tr.diverged
            res[ph] = {k: round(v, 4) for k, v in ss.items()} | {"pass": bool(ok)}
    else:
        w = t >= t[-1] - 2.0
        res["last_2s"] = {"f_n_mean_N": round(float(np.mean(tr.f_n[w])), 4),
                          "f_dn_mean_N": round(float(np.mean(tr.f_dn[w])), 4),
                          "f_rms_err_N": round(float(np.sqrt(np.mean((tr.f_n[w] - tr.f_dn[w]) ** 2))), 4),
                          "e_s_norm_max": round(float(np.nanmax(tr.e_s_norm[w])), 4)}
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("kind", choices=("test1", "test2", "explore"))
    ap.add_argument("names", nargs="+")
    ap.add_argument("--printed", action="store_true", help="the law as printed (option off)")
    ap.add_argument("--dur", type=float, default=25.0)
    ap.add_argument("--hold", action="store_true", help="Test 1's reference held at its first corner")
    ap.add_argument("--case", default="case1")
    ap.add_argument("--tendon-inputs", action="store_true", help="the law's arm inputs: the directions the tendons can realise (as the controller service on a multi-term basis)")
    ap.add_argument("--delays", action="store_true", help="the distributed stack's delays: 30 Hz features 50 ms late, 20 ms command dead time")
    ap.add_argument("--basis", default=None, help="strain basis of the plant and the law's model (e.g. quadratic)")
    ap.add_argument("--f", type=float, default=None, help="set-point (N) instead of 0.75 x the chain limit")
    ap.add_argument("--rate", type=float, nargs=3, default=None, metavar=("YAW", "ARM", "UAV"), help="the rate action's gains on the yaw rate, every strain rate and the UAV velocity")
    ap.add_argument("--null", action="store_true", help="the rate action projected on J_t's null space (CompliantParams.rate_null_space)")
    a = ap.parse_args()
    f_kw = {} if a.f is None else {"f_set": a.f}
    for name in a.names:
        if a.kind == "test2":
            sc = scn.test2_full(duration=a.dur, **f_kw)
        else:
            sc = scn.test1_full(case=a.case, duration=a.dur, hold_corner=a.hold, **f_kw)
        n_arm = 2
        if a.basis is not None and not a.tendon_inputs:
            from tdacm.model import CoupledSystem, SimParams
            n_arm = len(CoupledSystem(SimParams.preset("seed").with_basis(a.basis)).strain_coords(TENDON_STRAINS))
        c = controller(a.kind, name, a.printed, a.rate, a.null, n_arm)
        t0 = time.time()
        if a.delays:
            sc = replace(sc, feature_rate=30.0, feature_latency=0.05, command_delay=0.02)
        tr = run_model(c, sc, dynamics="full", strains=TENDON_STRAINS, basis=a.basis,
                       tendon_inputs=a.tendon_inputs)
        key = f"{a.kind} {name}{' printed' if a.printed else ''} {sc.name} f_set={sc.force_levels} basis={a.basis or 'constant'}{' tendon_inputs' if a.tendon_inputs else ''}{' delays' if a.delays else ''}{f' rate={a.rate}' if a.rate else ''}{' null' if a.null else ''}"
        print(json.dumps(report(key, tr, time.time() - t0, a.kind != "test2")), flush=True)
