"""Equal automated tuning of every controller (issue 5, 'A fair comparison').

One procedure, one budget, one cost, one scenario for all controllers; the scenario is the
tuning scenario (:func:`tdacm.experiments.scenarios.tuning_scenario`), never an evaluation one.

Procedure (seeded, deterministic): candidate 0 is the hand-set default; then half the budget
draws log-uniform samples over each gain's box; the other half is a (1+1) evolution strategy
in log space around the best so far, with a step that shrinks on failure (1/5th-rule style).

Cost: J = RMSE_time(||e_s||) / 0.01 + RMSE_time(e_f) / 0.1 N + 10 max(0, peak f_n - 2 max f_dn)
/ 1 N, and 1e3 + (fraction not run) * 1e3 for a diverged run (so that a run that lasts longer
costs less: where every candidate diverges, as the printed law on the full dynamics, the search
still has a direction).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tdacm import metrics as met
from tdacm.experiments.compliant import TENDON_DAMPING, TENDON_STRAINS, run_model
from tdacm.experiments.runner import DIVERGED_E_S, DIVERGED_F_N, Scenario, Trace, run
from tdacm.experiments.scenarios import DEFAULT_GAINS, make_controller, tuning_scenario

SPACES: dict[str, dict[str, tuple[float, float]]] = {
    "proposed": {"C1_s": (0.05, 100.0), "C2_s": (0.01, 100.0), "k_s": (1e-4, 5.0),
                 "C1_f": (0.1, 500.0), "C2_f": (0.1, 500.0), "k_f": (1e-8, 1e-2),
                 "Gamma_s": (1e-6, 1.0), "Gamma_f": (1e-3, 100.0)},
    "pd_pi": {"K_p": (0.1, 200.0), "K_d": (1e-4, 1.0), "K_pf": (0.1, 2000.0),
              "K_if": (0.1, 5000.0)},
    "cismc": {"k_i": (0.01, 200.0), "k_sigma": (0.1, 500.0), "eta": (1e-4, 5.0),
              "k_if": (0.1, 1000.0), "k_sigmaf": (0.1, 2000.0), "eta_f": (1e-3, 100.0)},
}
"""Search boxes (log-uniform) of the tuned gains, per controller."""

VISION_SCALE = 0.01
FORCE_SCALE_N = 0.1


def cost(tr: Trace) -> float:
    """The tuning cost of a run (module doc)."""
    if tr.diverged:
        return 1e3 + (1.0 - _fraction_run(tr)) * 1e3
    v = met.scalar_metrics(tr.t, tr.e_s_norm, "time").RMSE
    f = met.scalar_metrics(tr.t, tr.e_f, "time").RMSE
    over = max(0.0, float(np.max(tr.f_n)) - 2.0 * float(np.max(tr.f_dn)))
    J = v / VISION_SCALE + f / FORCE_SCALE_N + 10.0 * over
    return J if math.isfinite(J) else 2e3


def _fraction_run(tr: Trace) -> float:
    """Fraction of a diverged run before it was stopped (the runners hold the last sample
    after the stop, so the stop is the first sample past a divergence bound)."""
    seen = np.isfinite(tr.e_s_norm)
    if not seen.any():
        return 0.0
    k0 = int(np.argmax(seen))  # before the first features: no error yet
    bad = (tr.e_s_norm[k0:] > DIVERGED_E_S) | (tr.f_n[k0:] > DIVERGED_F_N)
    k = k0 + int(np.argmax(bad)) if bad.any() else tr.t.size
    return k / tr.t.size


@dataclass(frozen=True)
class TuneResult:
    """Best gains and cost, and every evaluation (gains, cost) in order."""

    controller: str
    best_gains: dict[str, float]
    best_cost: float
    default_cost: float
    history: list[tuple[dict[str, float], float]] = field(default_factory=list)
    budget: int = 0
    seed: int = 0
    projection: bool = False
    plant: str = "ideal"

    def as_dict(self) -> dict[str, Any]:
        return {
            "plant": self.plant,
            "controller": self.controller, "best_gains": self.best_gains,
            "best_cost": self.best_cost, "default_cost": self.default_cost, "budget": self.budget,
            "seed": self.seed, "projection": self.projection,
            "history": [{"gains": g, "cost": c} for g, c in self.history],
        }


def _clip(name: str, g: dict[str, float]) -> dict[str, float]:
    return {k: float(np.clip(v, *SPACES[name][k])) for k, v in g.items()}


def tune(
    name: str, budget: int = 60, seed: int = 0, scenario: Scenario | None = None,
    projection: bool = False, progress: Callable[[int, float], None] | None = None,
    plant: str = "ideal",
) -> TuneResult:
    """Tune controller ``name`` with ``budget`` closed-loop evaluations (module doc) on
    ``plant``: 'ideal' (the velocity plant of the runner) or 'full' (the UAV + compliant arm +
    tendon motors of :func:`tdacm.experiments.compliant.run_model`, the law on the bending
    strains with the damping of ``TENDON_DAMPING``)."""
    if plant not in ("ideal", "full"):
        raise ValueError(f"plant must be 'ideal' or 'full', got {plant!r}")
    sc = scenario or tuning_scenario()
    space = SPACES[name]
    keys = list(space)
    lo = np.log(np.array([space[k][0] for k in keys]))
    hi = np.log(np.array([space[k][1] for k in keys]))
    rng = np.random.default_rng(seed)
    history: list[tuple[dict[str, float], float]] = []

    def evaluate(g: dict[str, float]) -> float:
        if plant == "ideal":
            tr = run(make_controller(name, g, projection=projection, k_e_hat=sc.k_e_hat), sc)
        else:
            c = make_controller(name, g, projection=projection, k_e_hat=sc.k_e_hat,
                                damping=TENDON_DAMPING)
            tr = run_model(c, sc, dynamics="full", strains=TENDON_STRAINS)
        J = cost(tr)
        history.append((g, J))
        if progress is not None:
            progress(len(history), J)
        return J

    best = _clip(name, dict(DEFAULT_GAINS[name]))
    best_cost_so_far = evaluate(best)
    default_J = best_cost_so_far
    n_random = max(0, budget // 2 - 1)
    for _ in range(n_random):
        x = rng.uniform(lo, hi)
        g = {k: float(np.exp(v)) for k, v in zip(keys, x, strict=True)}
        cost_g = evaluate(g)
        if cost_g < best_cost_so_far:
            best, best_cost_so_far = g, cost_g
    step = 0.5 * (hi - lo) / 4.0
    for _ in range(budget - 1 - n_random):
        x = np.log(np.array([best[k] for k in keys])) + step * rng.normal(size=len(keys))
        x = np.clip(x, lo, hi)
        g = {k: float(np.exp(v)) for k, v in zip(keys, x, strict=True)}
        cost_g = evaluate(g)
        if cost_g < best_cost_so_far:
            best, best_cost_so_far = g, cost_g
            step = step * 1.5
        else:
            step = step * 0.85
    return TuneResult(name, best, best_cost_so_far, default_J, history, budget, seed, projection,
                      plant)


def scenario_with(sc: Scenario, **kw: Any) -> Scenario:
    """dataclasses.replace, re-exported for the CLI."""
    return replace(sc, **kw)
