# Exploration script behind docs/full_dynamics.md (not part of the package). The law options the
# batches passed through it (approach_speed_max, force_rates, ...) came from
# exploratory-options.patch, which applies only at ffd584e, where the batch scripts still are
# (docs/full_dynamics.md, Reproduce); here make_controller's own keywords pass through. The loop
# is tdacm.experiments.compliant.run_model, instrumented through its on_step hook.
"""ex2.go(...): one Test 1 run on the full dynamics with the extra channels the batches printed."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from tdacm import lines
from tdacm import trajectories as tr_
from tdacm.control.gains import packaged_gains_path, parse_gains_yaml
from tdacm.control.linalg import DampingParams
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_DAMPING, TENDON_STRAINS, StepTaken, run_model
from tdacm.se3 import log_so3


def _tuned(name: str) -> dict[str, float]:
    """The shipped tuned gains of ``name`` (tdacm/control/gains/<name>_ideal.yaml)."""
    return dict(parse_gains_yaml(packaged_gains_path(name, "ideal").read_text()).gains)


def _hold_ref(sc: Any) -> tr_.Reference:
    t = np.arange(round(sc.duration / sc.dt) + 1) * sc.dt
    return tr_.square_reference(t, phase=1e3, t_switch=sc.force_switch_time)


class Extras:
    """Per-step channels beyond the Trace, recorded from run_model's on_step hook."""

    def __init__(self, ref: tr_.Reference, arm: list[int]) -> None:
        K = ref.t.size
        self.arm = arm
        self.ref, self.target = ref, tr_.triangle_target()
        self.ex: dict[str, np.ndarray] = {
            "tilt": np.zeros(K), "q": np.zeros((K, len(arm))), "vu": np.zeros((K, 4)),
            "es_real": np.full(K, np.nan), "rot_err": np.zeros((K, 3)), "pos_err": np.zeros((K, 3)),
            "roll": np.zeros(K), "p_uav": np.zeros((K, 3)), "v_uav": np.zeros((K, 3)),
        }

    def __call__(self, st: StepTaken) -> None:
        ex, k, R, T = self.ex, st.k, st.R_w_uav, st.T_w_cam
        m = st.state.model
        T_d = self.ref.T_w_cam_d[k]
        ex["rot_err"][k] = log_so3(T_d[:3, :3].T @ T[:3, :3])
        ex["pos_err"][k] = T_d[:3, :3].T @ (T[:3, 3] - T_d[:3, 3])
        ex["roll"][k] = float(np.arcsin(np.clip(R[2, 1], -1, 1)))
        ex["p_uav"][k] = m.p_w_uav
        ex["v_uav"][k] = R @ np.asarray(m.eta_uav[3:])
        ex["tilt"][k] = float(np.arccos(np.clip(R[2, 2], -1, 1))) * np.sign(R[1, 2])
        ex["q"][k] = np.asarray(m.q)[self.arm]
        ex["vu"][k] = st.q_dot_cmd[:4]
        s_real = tr_.project_target(T, self.target)
        ex["es_real"][k] = float(np.linalg.norm(lines.feature_error(self.ref.s_d[k], s_real)))


def go(hold: bool = True, name: str = "proposed", gains: Any = "tuned", dur: float = 3.0,
       k_e_hat: float = 1e4, projection: bool = True, case: str = "case1", csm: float = 0.0,
       step: float = 0.5, damping: dict | None = None, sc_kw: dict | None = None,
       real: bool = False, preload: float | None = None, plant_kw: dict | None = None,
       **kw: Any) -> tuple[dict, Any, dict]:
    from tdacm.actuators import TendonDriveParams

    drive = None if preload is None else TendonDriveParams(preload=preload)
    if gains == "tuned":
        gains = _tuned(name)
    elif gains == "default":
        gains = None
    else:
        gains = {**_tuned(name), **gains}
    sc = replace(scn.test1(case, duration=dur), k_e_hat=k_e_hat, closing_speed_max=csm, **(sc_kw or {}))
    d = TENDON_DAMPING if damping is None else DampingParams(**damping)
    c = scn.make_controller(name, gains, projection=projection, k_e_hat=k_e_hat, damping=d,
                            closing_speed_max=csm, **kw)
    from tdacm.experiments.runner import reference_for

    ref = _hold_ref(sc) if hold else reference_for(sc)
    from tdacm.model import CoupledSystem, SimParams

    arm = list(CoupledSystem(SimParams.preset("seed")).strain_coords(TENDON_STRAINS))
    extras = Extras(ref, arm)
    t0 = time.time()
    tr = run_model(c, sc, dynamics="full", strains=TENDON_STRAINS, ref=ref, drive=drive,
                   real_camera=real, plant_overrides=plant_kw, on_step=extras)
    ex = extras.ex
    t = tr.t
    res: dict[str, Any] = dict(wall=round(time.time() - t0, 1), diverged=bool(tr.diverged),
                               peak=round(float(np.nanmax(tr.f_n)), 3),
                               t_end=float(t[np.isfinite(ex["es_real"])][-1]))
    for a in np.arange(0, dur, step):
        m = (t >= a) & (t < a + step)
        res[f"{a:.1f}"] = "f={:.3f} es={:.4f} esr={:.3f} tilt={:.3f} q={} vu={}".format(
            np.nanmean(tr.f_n[m]), np.nanmean(tr.e_s_norm[m]), np.nanmean(ex["es_real"][m]),
            np.nanmean(ex["tilt"][m]), np.round(np.nanmean(ex["q"][m], 0), 3),
            np.round(np.nanmean(ex["vu"][m], 0), 4))
    return ex, tr, res


def dump(ex: dict, tr: Any, a: float, b: float, step: float = 0.1) -> None:
    t = tr.t
    for x in np.arange(a, b, step):
        m = (t >= x) & (t < x + step)
        if not m.any():
            break
        print("{:.2f} f={:.3f} es={:.4f} tilt={:.3f} q={} vu={} pcam={}".format(
            x, np.nanmean(tr.f_n[m]), np.nanmean(tr.e_s_norm[m]), np.nanmean(ex["tilt"][m]),
            np.round(np.nanmean(ex["q"][m], 0), 3), np.round(np.nanmean(ex["vu"][m], 0), 3),
            np.round(np.nanmean(tr.p_cam[m], 0) * 1000, 1)))


if __name__ == "__main__":
    args = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
    ex, tr, res = go(**args)
    for k, v in res.items():
        print(k, v)
