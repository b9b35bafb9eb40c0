"""Controller step cost: each law's ``step`` and the ControllerCore event path, as ratios to a
baseline measured in the same run (one np.linalg.pinv of the 6x6 interaction matrix, the least
any IBVS step must do). Prints one JSON object: per case the mean and the median (us) of single
calls, and the median's ratio to the baseline's median.

Cases:

- ``<law>[_projection]``: the law's step alone on one held ControlInputs (the camera twist
  plant, J_t = None).
- ``core_wrench_event``: the core with ``jacobian="camera"`` (the rigid-mount default), a new
  vehicle state before every wrench (timed together, as the issue's figure).
- ``core_wrench_held``: the same core, wrenches only (the held lines and state reused): what
  ``controller/status.compute_ns`` measures on most steps, the state coming at 100 Hz.
- ``core_full_wrench_event``: the core the sim stack runs (``build_core`` with
  ``plant_dynamics=full``: the model's J_t in the virtual camera, the compliant option, the
  bending strains), with a new vehicle *and* arm state before every wrench, so that the
  kinematics, J_t and its pseudo-inverses are recomputed at every wrench (the worst case);
  lines every 33 ms, stamped 25 ms old (their capture state comes from the core's history of
  64 states, 64 ms at this state rate: at most 58 ms old lines stay inside it).
- ``core_full_wrench_mix``: the same core at the stack's rates: a wrench every 1 ms, vehicle
  and arm state every 10 ms, lines every 33 ms (40 ms old); only the wrench events are timed.

``--n`` sets the number of timed calls per case (default 2000). ``--clock cpu`` times each call
in the thread's CPU time (``time.thread_time_ns``) instead of the wall clock: on a shared box
the wall-clock median carries the other processes' preemption, the CPU time does not.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from tdacm import lines
from tdacm import trajectories as trj
from tdacm.control import core as cc
from tdacm.control.laws import ControlInputs
from tdacm.experiments.scenarios import CONTROLLERS, make_controller

N = 2000
MS = 1_000_000
CLOCK = time.perf_counter_ns


def _time(fn: Callable[[], object], n: int = N) -> tuple[float, float]:
    """(mean, median) s of ``n`` single calls of ``fn`` (after one untimed call)."""
    fn()
    ts = np.empty(n)
    clock = CLOCK
    for i in range(n):
        t0 = clock()
        fn()
        ts[i] = clock() - t0
    return float(ts.mean()) * 1e-9, float(np.median(ts)) * 1e-9


def _quat_z(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def _full_core(s: np.ndarray, ref: cc.ReferenceEvent) -> cc.ControllerCore:
    """The sim stack's controller core (deploy/sim.yaml: plant_dynamics full, seed_probe),
    started on a vehicle and arm state and lines."""
    from services.controller.service import ControllerSettings, build_core

    core = build_core(ControllerSettings(plant_dynamics="full", model_preset="seed_probe",
                                         auto_start=True))
    n_q = core.params.system.n_q  # type: ignore[union-attr]
    core.step(ref)
    core.step(cc.VehicleEvent(0, np.array([0.0, -0.86, 1.0]), _quat_z(np.pi / 2)))
    core.step(cc.ArmEvent(0, np.zeros(n_q), np.zeros(n_q)))
    core.step(cc.LinesEvent(0, (0, 1, 2), s))
    core.step(cc.WrenchEvent(0, np.zeros(6)))
    return core


class _FullStream:
    """Events for the full core from 1 ms on: a wrench per ms (the push on the wall between
    0.2 and 1.0 N), vehicle and arm state every ``state_every`` ms with a small drift, lines
    every 33 ms stamped ``lines_age_ms`` old, the reference (unchanged) every 10 ms."""

    def __init__(self, core: cc.ControllerCore, s: np.ndarray, state_every: int,
                 lines_age_ms: int) -> None:
        self.core, self.s, self.every, self.age = core, s, state_every, lines_age_ms
        self.n_q = core.params.system.n_q  # type: ignore[union-attr]
        self.k = 0
        self.rng = np.random.default_rng(0)
        self.modes: dict[str, int] = {}  # of the wrench steps' statuses

    def pre(self) -> None:
        """The held inputs of the next ms (untimed in the mix)."""
        self.k += 1
        k, t = self.k, self.k * MS
        if k % self.every == 0:
            d = 1e-4 * self.rng.standard_normal(3)
            self.core.step(cc.VehicleEvent(t, np.array([0.0, -0.86, 1.0]) + d,
                                           _quat_z(np.pi / 2 + d[0])))
            q = 1e-3 * self.rng.standard_normal(self.n_q)
            self.core.step(cc.ArmEvent(t, q, 0.1 * q))
        if k % 10 == 0:  # the reference service's 100 Hz: the same set-point, a new message
            ref = self.core.state.reference
            assert ref is not None
            self.core.step(replace(ref, stamp_ns=t, s_d=np.array(ref.s_d),
                                   s_d_dot=np.array(ref.s_d_dot)))
        if k % 33 == 0:
            s = self.s + 1e-4 * self.rng.standard_normal(self.s.shape)
            self.core.step(cc.LinesEvent(max(0, t - self.age * MS), (0, 1, 2), s))

    def wrench(self) -> None:
        f = 0.6 + 0.4 * np.sin(self.k / 90)
        outs = self.core.step(cc.WrenchEvent(self.k * MS, np.array([0.0, 0.0, 0.0, 0.0, 0.0, -f])))
        mode = outs[-1].mode  # type: ignore[union-attr]
        self.modes[mode] = self.modes.get(mode, 0) + 1

    def both(self) -> None:
        self.pre()
        self.wrench()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=N, help="timed calls per case")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall: perf_counter_ns; cpu: the thread's CPU time (thread_time_ns)")
    args = ap.parse_args()
    n = args.n
    global CLOCK
    CLOCK = time.perf_counter_ns if args.clock == "wall" else time.thread_time_ns
    ref = trj.square_reference(np.array([0.0]))
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target())
    e_s = lines.feature_error(ref.s_d[0], s)
    L = lines.stack_interaction(ref.s_d[0] - e_s, cc.PAPER_PLANE_CAM)
    inp = ControlInputs(dt=1e-3, e_s=e_s, s_d_dot=np.zeros(6), L=L, J_t=None, f_n=1.0, f_dn=2.5,
                        f_dn_dot=0.0, line_ids=(0, 1, 2))
    base, base_med = _time(lambda: np.linalg.pinv(L), n)
    out: dict[str, object] = {"baseline": "np.linalg.pinv(L 6x6)", "baseline_us": base * 1e6,
                              "baseline_median_us": base_med * 1e6, "n": n,
                              "clock": args.clock}

    def put(key: str, t: tuple[float, float]) -> None:
        out[f"{key}_us"] = t[0] * 1e6
        out[f"{key}_median_us"] = t[1] * 1e6
        out[f"{key}_ratio"] = t[1] / base_med  # medians

    for name in CONTROLLERS:
        for proj in (False, True):
            c = make_controller(name, projection=proj)
            st = c.init_state()
            put(f"{name}{'_projection' if proj else ''}",
                _time(lambda c=c, st=st: c.step(st, inp), n))
    core = cc.ControllerCore(cc.CoreParams(controller=make_controller("proposed"),
                                           auto_start=True))
    ref_ev = cc.ReferenceEvent(0, (0, 1, 2), ref.s_d[0], np.zeros(6), 2.5, 0.0)
    core.step(ref_ev)
    core.step(cc.VehicleEvent(0, np.array([0.0, -1 / 3, 0.0]), _quat_z(np.pi / 2)))
    core.step(cc.LinesEvent(0, (0, 1, 2), s.reshape(-1, 2)))
    k = [1]

    def core_wrench() -> None:
        k[0] += 1
        core.step(cc.VehicleEvent(k[0] * 1000, np.array([0.0, -1 / 3, 0.0]), _quat_z(np.pi / 2)))
        core.step(cc.WrenchEvent(k[0] * 1000, np.array([0, 0, 0, 0, 0, 1.0])))

    put("core_wrench_event", _time(core_wrench, n))

    def core_wrench_held() -> None:
        k[0] += 1
        core.step(cc.WrenchEvent(k[0] * 1000, np.array([0, 0, 0, 0, 0, 1.0])))

    put("core_wrench_held", _time(core_wrench_held, n))
    s_full = s.reshape(-1, 2)
    ref_full = cc.ReferenceEvent(0, (0, 1, 2), ref.s_d[0], np.zeros(6), 0.5, 0.0)
    worst = _FullStream(_full_core(s_full, ref_full), s_full, state_every=1, lines_age_ms=25)
    put("core_full_wrench_event", _time(worst.both, n))
    mix = _FullStream(_full_core(s_full, ref_full), s_full, state_every=10, lines_age_ms=40)
    mix.both()
    ts = np.empty(n)
    clock = CLOCK
    for i in range(n):
        mix.pre()
        t0 = clock()
        mix.wrench()
        ts[i] = clock() - t0
    put("core_full_wrench_mix", (float(ts.mean()) * 1e-9, float(np.median(ts)) * 1e-9))
    out["core_full_modes"] = {"event": worst.modes, "mix": mix.modes}  # no 'safe' steps
    out["budget_1kHz_fraction_proposed"] = out["proposed_us"] / 1000.0  # type: ignore[operator]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
