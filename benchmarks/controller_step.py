"""Controller step cost: each law's ``step`` and the ControllerCore event path, as ratios to a
baseline measured in the same run (one np.linalg.pinv of the 6x6 interaction matrix, the least
any IBVS step must do). Prints one JSON object."""

from __future__ import annotations

import json
import time

import numpy as np

from tdacm import lines
from tdacm import trajectories as trj
from tdacm.control import core as cc
from tdacm.control.laws import ControlInputs
from tdacm.experiments.scenarios import CONTROLLERS, make_controller

N = 2000


def _time(fn, n: int = N) -> float:  # type: ignore[no-untyped-def]
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ref = trj.square_reference(np.array([0.0]))
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target())
    e_s = lines.feature_error(ref.s_d[0], s)
    L = lines.stack_interaction(ref.s_d[0] - e_s, cc.PAPER_PLANE_CAM)
    inp = ControlInputs(dt=1e-3, e_s=e_s, s_d_dot=np.zeros(6), L=L, J_t=None, f_n=1.0, f_dn=2.5,
                        f_dn_dot=0.0, line_ids=(0, 1, 2))
    base = _time(lambda: np.linalg.pinv(L))
    out: dict[str, object] = {"baseline": "np.linalg.pinv(L 6x6)", "baseline_us": base * 1e6}
    for name in CONTROLLERS:
        for proj in (False, True):
            c = make_controller(name, projection=proj)
            st = c.init_state()
            dt = _time(lambda c=c, st=st: c.step(st, inp))
            key = f"{name}{'_projection' if proj else ''}"
            out[f"{key}_us"] = dt * 1e6
            out[f"{key}_ratio"] = dt / base
    core = cc.ControllerCore(cc.CoreParams(controller=make_controller("proposed"),
                                           auto_start=True))
    core.step(cc.ReferenceEvent(0, (0, 1, 2), ref.s_d[0], np.zeros(6), 2.5, 0.0))
    core.step(cc.VehicleEvent(0, np.array([0.0, -1 / 3, 0.0]),
                              np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])))
    core.step(cc.LinesEvent(0, (0, 1, 2), s.reshape(-1, 2)))
    k = [1]

    def core_wrench() -> None:
        k[0] += 1
        core.step(cc.VehicleEvent(k[0] * 1000, np.array([0.0, -1 / 3, 0.0]),
                                  np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])))
        core.step(cc.WrenchEvent(k[0] * 1000, np.array([0, 0, 0, 0, 0, 1.0])))

    dt = _time(core_wrench)
    out["core_wrench_event_us"] = dt * 1e6
    out["core_wrench_event_ratio"] = dt / base
    out["budget_1kHz_fraction_proposed"] = out["proposed_us"] / 1000.0  # type: ignore[operator]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
