"""The buckling guard on the seed rod's full dynamics (issue 16, item 5), in process.

The proposed law with the compliant option holds 75 % of the seed_probe chain limit (0.81 N);
at 1.5 s the reference commands the paper's 2.5 N. Without the guard the chain folds and the
view is lost (about 2.37 s; 2.05 s while the controller's virtual camera kept the arm's bend).
The guard, evaluated on that run's trace, trips before the fold; the supervisor in the loop
(tdacm.safety with the guard, obeyed as the controller obeys it) trips at the step, keeps the
peak force below 1.2 x the limit and retreats cleanly: the probe leaves the wall and the view
is kept. About 5.6 s simulated (two runs)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tdacm import safety as sf
from tdacm.buckling import BucklingGuard, BucklingParams, chain_limit
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_STRAINS, StepView, SupervisorInLoop, run_model
from tdacm.experiments.runner import Scenario, reference_for
from tdacm.trajectories import Reference

LIMIT = chain_limit("seed_probe")  # 1.085 N
T_STEP, F_FAULT = 1.5, 2.5
T_RUN = 2.6  # s: the unguarded run, long enough for the fold (at 2.37 s)


def fault(duration: float) -> tuple[Scenario, Reference]:
    sc = scn.test1_full(f_set=0.75 * LIMIT, duration=duration, hold_corner=True)
    ref = reference_for(sc)
    f = np.where(ref.t >= T_STEP, F_FAULT, ref.f_dn)
    return sc, replace(ref, f_dn=f, f_dn_dot=np.zeros_like(f))


def first_trip(views: list[StepView], p: BucklingParams) -> tuple[float, str] | None:
    g = BucklingGuard(p)
    for v in views:
        ns = round(v.t * 1e9)
        why = (g.reference(v.f_dn) or g.force(v.f_n) or g.strain_rates(ns, v.q_dot)
               or g.yaw_rate(ns, v.yaw_rate))
        if why:
            return v.t, why
    return None


def test_guard_trips_before_the_fold_and_retreats_cleanly() -> None:
    # 1. no guard: the push past the limit folds the chain and the view is lost
    sc, ref = fault(T_RUN)
    views: list[StepView] = []

    def record(v: StepView) -> None:
        views.append(v)

    tr = run_model(scn.full_controller("proposed"), sc, dynamics="full", strains=TENDON_STRAINS,
                   ref=ref, supervise=record)
    assert tr.diverged
    t_fold = float(tr.t[np.argmax(tr.e_s_norm >= 1.0)])
    assert T_STEP < t_fold < T_RUN
    f_meas = np.array([v.f_n for v in views])
    t_v = np.array([v.t for v in views])
    # the guard on that trace: the reference at the step
    trip = first_trip(views, BucklingParams(LIMIT))
    assert trip is not None and trip[0] == T_STEP and "reference f_dn 2.50 N" in trip[1]
    # the measured signs alone (a set-point the supervisor never saw): still before the fold,
    # with the force until then below 1.2 x the limit
    trip = first_trip(views, BucklingParams(LIMIT, reference_fraction=1e3))
    assert trip is not None and T_STEP < trip[0] < t_fold, trip
    assert f_meas[t_v <= trip[0]].max() < 1.2 * LIMIT

    # 2. the supervisor in the loop, its defaults plus the guard
    sc, ref = fault(3.0)
    sup = sf.SafetySupervisor(sf.SafetyParams(
        contact_axis_ft=(1.0, 0.0, 0.0), buckling=BucklingParams(LIMIT, label="seed_probe")))
    loop = SupervisorInLoop(sup)
    tr = run_model(scn.full_controller("proposed"), sc, dynamics="full", strains=TENDON_STRAINS,
                   ref=ref, supervise=loop)
    assert loop.trip_t is not None and T_STEP <= loop.trip_t < t_fold
    assert any(r.startswith("buckling: reference f_dn 2.50 N") for r in loop.reasons)
    levels = np.array(loop.levels)
    assert sf.Level.RETREAT in levels[:, 1] and levels[-1, 1] == sf.Level.HOLD and sup.latched
    assert tr.f_n.max() < 1.2 * LIMIT             # the peak, retreat included
    assert not tr.diverged    # the view is kept: ||e_s|| after the trip stays below 0.1
    assert np.nanmax(tr.e_s_norm[tr.t >= T_STEP]) < 0.1
    after = tr.t >= T_STEP + 0.5
    assert tr.f_n[after].max() == 0.0             # off the wall from 0.5 s after the trip on
    assert tr.pen[-1] < -0.005                    # and more than 5 mm away at the end
