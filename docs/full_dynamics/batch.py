# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
"""Runs behind docs/full_dynamics.md: the full dynamics (UAV + GVS arm + tendon motors), Test 1's first
corner held (s_d constant, f_dn = 2.5 N), the law on the bending strains, J_t damped below 0.2."""
import os
import json, sys
import numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ex2

OPT = dict(k_e_hat=10, approach_speed_max=0.01, contact_threshold=0.1)
P_F = {"C1_f": 0.3, "C2_f": 0.05, "k_f": 0.0, "Gamma_f": 0.1}
PD = {"K_p": 1.0, "K_d": 0.5, "K_pf": 0.3, "K_if": 0.1}
RUNS = {
    "proposed tuned, k_e_hat 1e4 (today)": dict(name="proposed", gains="tuned"),
    "proposed tuned, k_e_hat 100": dict(name="proposed", gains="tuned", k_e_hat=100),
    "proposed force gains, options, preload 0.5, virtual cam": dict(name="proposed", gains=P_F, **OPT, preload=0.5, real=False, force_rates=(0, 1, 2)),
    "proposed force gains, options, preload 6, virtual cam": dict(name="proposed", gains=P_F, **OPT, preload=6, real=False, force_rates=(0, 1, 2)),
    "proposed force gains, options, preload 6, real cam": dict(name="proposed", gains=P_F, **OPT, preload=6, real=True, force_rates=(0, 1, 2)),
    "proposed, options, preload 6, real cam, observer 0.2 s": dict(name="proposed", gains=P_F, **OPT, preload=6, real=True, force_rates=(0, 1, 2), observer_tau_s=0.2),
    "pd_pi K_d 0, options, preload 6, real cam": dict(name="pd_pi", gains={**PD, "K_d": 0.0}, **OPT, preload=6, real=True, force_rates=(0, 1, 2)),
    "pd_pi K_d 0.5, options, preload 0.5, real cam": dict(name="pd_pi", gains=PD, **OPT, preload=0.5, real=True, force_rates=(0, 1, 2)),
    "pd_pi K_d 0.5, options, preload 6, virtual cam": dict(name="pd_pi", gains=PD, **OPT, preload=6, real=False, force_rates=(0, 1, 2)),
    "pd_pi K_d 0.5, options, preload 6, real cam": dict(name="pd_pi", gains=PD, **OPT, preload=6, real=True, force_rates=(0, 1, 2)),
    "pd_pi K_d 0.5, K_if 0.03, options, preload 6, real cam": dict(name="pd_pi", gains={**PD, "K_if": 0.03}, **OPT, preload=6, real=True, force_rates=(0, 1, 2)),
}
dur = float(sys.argv[1]) if len(sys.argv) > 1 else 12.0
sel = sys.argv[2:] or list(RUNS)
rows = {}
for key in sel:
    kw = dict(RUNS[key])
    ex, tr, _ = ex2.go(dur=dur, **kw)
    t = tr.t
    ok = np.isfinite(ex["es_real"]) & (t <= (t[np.argmax(tr.e_s_norm > 1.0)] if tr.diverged else t[-1]))
    t_end = float(t[ok][-1])
    last = ok & (t > t_end - 2.0)
    row = dict(view_kept=not tr.diverged, t_lost=None if not tr.diverged else round(t_end, 2),
               peak_f=round(float(np.nanmax(tr.f_n[ok])), 3),
               f_last2s=round(float(np.mean(tr.f_n[last])), 3), es_last2s=round(float(np.mean(tr.e_s_norm[last])), 4),
               tilt_max=round(float(np.max(ex["tilt"][ok])), 3),
               t_f_2_25=None if not np.any(tr.f_n[ok] > 2.25) else round(float(t[ok][np.argmax(tr.f_n[ok] > 2.25)]), 2))
    rows[key] = row
    print(key, json.dumps(row), flush=True)
if not sys.argv[2:]:  # the full table only
    json.dump(rows, open(f"findings/batch_{int(dur)}.json", "w"), indent=1)
