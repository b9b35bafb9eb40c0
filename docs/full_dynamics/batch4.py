# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
import os
import sys
import numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ex2
P_F = {"C1_f": 0.3, "C2_f": 0.05, "k_f": 0.0, "Gamma_f": 0.1}
OPT = dict(k_e_hat=10, approach_speed_max=0.01, contact_threshold=0.1, preload=6, real=True, force_rates=(0, 1, 2))
RUNS = {
 "proposed best options, wall mu 0.5": dict(OPT, name="proposed", gains=P_F, plant_kw={"wall": {"mu": 0.5}}),
 "pd_pi best, wall mu 0.5": dict(OPT, name="pd_pi", gains={"K_p": 1.0, "K_d": 0.5, "K_pf": 0.3, "K_if": 0.03}, plant_kw={"wall": {"mu": 0.5}}),
}
dur = float(sys.argv[1])
for key in sys.argv[2:] or RUNS:
    ex, tr, _ = ex2.go(dur=dur, **RUNS[key])
    t = tr.t
    ok = np.isfinite(ex["es_real"]) & (t <= (t[np.argmax(tr.e_s_norm > 1.0)] if tr.diverged else t[-1]))
    print(key, "diverged", tr.diverged, "t_end", round(float(t[ok][-1]), 2), "peak", round(float(np.nanmax(tr.f_n[ok])), 3))
    for a in np.arange(0, dur, 2.0):
        m = ok & (t >= a) & (t < a + 2)
        if m.any():
            print("  %4.1f f=%.3f (min %.3f max %.3f) es=%.4f tilt=%.3f" % (a, tr.f_n[m].mean(), tr.f_n[m].min(), tr.f_n[m].max(), tr.e_s_norm[m].mean(), ex["tilt"][m].mean()), flush=True)
