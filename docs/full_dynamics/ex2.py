# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
import os
import sys, time, json
from dataclasses import replace
import numpy as np
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_STRAINS, TENDON_DAMPING
from tdacm.experiments.tuned import TUNED_GAINS
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rm import run_model
from tdacm.control.linalg import DampingParams

import rm as _rm
from tdacm import trajectories as _tr
def _hold_ref(sc):
    t = np.arange(round(sc.duration / sc.dt) + 1) * sc.dt
    return _tr.square_reference(t, phase=1e3, t_switch=sc.force_switch_time)
def go(hold=True, name="proposed", gains="tuned", dur=3.0, k_e_hat=1e4, projection=True, case="case1", csm=0.0, step=0.5, damping=None, sc_kw=None, real=False, preload=None, plant_kw=None, **kw):
    from tdacm.actuators import TendonDriveParams
    drive = None if preload is None else TendonDriveParams(preload=preload)
    if gains == "tuned": gains = dict(TUNED_GAINS[name])
    elif gains == "default": gains = None
    else: gains = {**TUNED_GAINS[name], **gains}
    sc = replace(scn.test1(case, duration=dur), k_e_hat=k_e_hat, closing_speed_max=csm, **(sc_kw or {}))
    d = TENDON_DAMPING if damping is None else DampingParams(**damping)
    c = scn.make_controller(name, gains, projection=projection, k_e_hat=k_e_hat, damping=d, closing_speed_max=csm, **kw)
    _rm.reference_for = _hold_ref if hold else __import__('tdacm.experiments.runner', fromlist=['x']).reference_for
    t0 = time.time()
    ex, tr = run_model(c, sc, dynamics="full", strains=TENDON_STRAINS, real_camera=real, drive=drive, plant_kw=plant_kw)
    wall = time.time() - t0
    t = tr.t
    res = dict(wall=round(wall,1), diverged=bool(tr.diverged), peak=round(float(np.nanmax(tr.f_n)),3), t_end=float(t[np.isfinite(ex["es_real"])][-1]))
    for a in np.arange(0, dur, step):
        m = (t >= a) & (t < a + step)
        res[f"{a:.1f}"] = "f=%.3f es=%.4f esr=%.3f tilt=%.3f q=%s vu=%s" % (np.nanmean(tr.f_n[m]), np.nanmean(tr.e_s_norm[m]), np.nanmean(ex["es_real"][m]), np.nanmean(ex["tilt"][m]), np.round(np.nanmean(ex["q"][m],0),3), np.round(np.nanmean(ex["vu"][m],0),4))
    return ex, tr, res

if __name__ == "__main__":
    args = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
    ex, tr, res = go(**args)
    for k, v in res.items(): print(k, v)

def dump(ex, tr, a, b, step=0.1):
    t = tr.t
    for x in np.arange(a, b, step):
        m = (t >= x) & (t < x + step)
        if not m.any(): break
        print("%.2f f=%.3f es=%.4f tilt=%.3f q=%s vu=%s pcam=%s" % (x, np.nanmean(tr.f_n[m]), np.nanmean(tr.e_s_norm[m]), np.nanmean(ex["tilt"][m]), np.round(np.nanmean(ex["q"][m],0),3), np.round(np.nanmean(ex["vu"][m],0),3), np.round(np.nanmean(tr.p_cam[m],0)*1000,1)))
