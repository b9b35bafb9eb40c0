"""Equal automated tuning of every controller (issues 5 and 16, 'A fair comparison').

One procedure, one budget, one cost, one scenario for all controllers; the scenario is a
tuning scenario (:func:`tdacm.experiments.scenarios.tuning_scenario`, on the full dynamics
:func:`~tdacm.experiments.scenarios.tuning_scenario_full`), never an evaluation one.

Procedure: an Optuna study (:func:`study`), seeded and reproducible. Trial 0 is the hand-set
gains (the laws' defaults on the ideal plant, the shipped ``<law>_full.yaml`` on the full
dynamics); then Optuna's TPE
sampler (multivariate, fixed seed) proposes the others over each gain's log-uniform box,
``batch`` trials at a time, ask-tell: the batch is asked in order, evaluated by whatever maps
it (serially, a process pool or a Dask cluster; :data:`MapFn`), and told in the same order. So
the result depends on (seed, budget, batch) only, not on the number of workers or the engine.
The stopping rule (:func:`converged`): the best cost has not moved by more than 2 % over the
last third of the trials run.

Why TPE and not CMA-ES: the affordable budgets on the full dynamics are 10-20 trials per gain.
CMA-ES's default population for 4-8 gains is 8-10, so that is 4-8 generations, too few for its
covariance to adapt, while TPE models every finished trial once its start-up trials
(``n_startup``) are done. Both rank trials
rather than average costs, so the 1e3+ costs of diverged runs do not swamp the rest.

Cost: J = RMSE_time(||e_s||) / 0.01 + RMSE_time(e_f) / 0.1 N + 10 max(0, peak f_n - F) / 1 N,
with F = 2 max f_dn (ideal plant) or the chain limit (full dynamics: past it the arm folds,
so a peak that the ideal plant's 2 max f_dn, 1.65 N here, would still allow is a fold), and
1e3 + (fraction not run) * 1e3 for a diverged run (so that a run that lasts longer costs less:
where every candidate diverges, as the printed law on the full dynamics, the search still has
a direction).

Pure: no I/O, no clock; :func:`evaluate` is a top-level function of picklable data so that
any process can run it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import optuna

from tdacm import metrics as met
from tdacm.control.gains import full_gains, gains_model
from tdacm.experiments.compliant import TENDON_STRAINS, run_model
from tdacm.experiments.runner import DIVERGED_E_S, DIVERGED_F_N, Scenario, Trace, run
from tdacm.experiments.scenarios import (
    SEED_CHAIN_LIMIT_N,
    full_controller,
    make_controller,
    tuning_scenario,
    tuning_scenario_full,
)

SPACES: dict[str, dict[str, tuple[float, float]]] = {
    "proposed": {"C1_s": (0.05, 100.0), "C2_s": (0.01, 100.0), "k_s": (1e-4, 5.0),
                 "C1_f": (0.1, 500.0), "C2_f": (0.1, 500.0), "k_f": (1e-8, 1e-2),
                 "Gamma_s": (1e-6, 1.0), "Gamma_f": (1e-3, 100.0)},
    "pd_pi": {"K_p": (0.1, 200.0), "K_d": (1e-4, 1.0), "K_pf": (0.1, 2000.0),
              "K_if": (0.1, 5000.0)},
    "cismc": {"k_i": (0.01, 200.0), "k_sigma": (0.1, 500.0), "eta": (1e-4, 5.0),
              "k_if": (0.1, 1000.0), "k_sigmaf": (0.1, 2000.0), "eta_f": (1e-3, 100.0)},
}
"""Search boxes (log-uniform) of the tuned gains on the ideal plant, per controller."""

FULL_SPAN = 10.0
"""Each full-dynamics box spans the shipped gain / FULL_SPAN to the shipped gain x FULL_SPAN."""


def full_spaces() -> dict[str, dict[str, tuple[float, float]]]:
    """Search boxes (log-uniform) on the full dynamics: a decade either side of every gain of
    the shipped ``<law>_full.yaml`` (:func:`tdacm.control.gains.full_gains`: the hand-set
    gains, which already hold Test 1 there, until a tuned file is installed over them; the same
    relative width for every law and gain); a gain set to zero by hand (PD/PI's K_d, the
    proposed law's k_f) keeps its :data:`SPACES` box, whose lower bound stands for the zero.
    The k_e_hat of each law stays the file's (the force gains are in its units)."""
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for name in SPACES:
        g = full_gains(name).gains
        out[name] = {k: ((float(v) / FULL_SPAN, float(v) * FULL_SPAN) if v > 0.0
                         else SPACES[name][k]) for k, v in g.items()}
    return out


VISION_SCALE = 0.01
FORCE_SCALE_N = 0.1
CONVERGENCE_TOL = 0.02
"""The stopping rule's bound on the best cost's relative move over the last third."""
CONVERGENCE_WINDOW = 1.0 / 3.0


def cost(tr: Trace, peak_limit_N: float | None = None) -> float:
    """The tuning cost of a run (module doc); ``peak_limit_N``: F (None: 2 max f_dn)."""
    if tr.diverged:
        return 1e3 + (1.0 - _fraction_run(tr)) * 1e3
    v = met.scalar_metrics(tr.t, tr.e_s_norm, "time").RMSE
    f = met.scalar_metrics(tr.t, tr.e_f, "time").RMSE
    F = 2.0 * float(np.max(tr.f_dn)) if peak_limit_N is None else peak_limit_N
    over = max(0.0, float(np.max(tr.f_n)) - F)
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


PLANTS = ("ideal", "full")


def spaces(plant: str) -> dict[str, dict[str, tuple[float, float]]]:
    """The search boxes of ``plant``: :data:`SPACES` or :func:`full_spaces`."""
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    return SPACES if plant == "ideal" else full_spaces()


def hand_gains(name: str, plant: str) -> dict[str, float]:
    """The hand-set gains of ``name`` on ``plant`` (the law's defaults on the ideal plant,
    :func:`~tdacm.control.gains.full_gains` on the full dynamics), clipped into its box
    (trial 0)."""
    base = (gains_model(name)().model_dump() if plant == "ideal"
            else full_gains(name).gains)
    box = spaces(plant)[name]
    return {k: float(np.clip(float(base[k]), *box[k])) for k in box}


def tuning_k_e_hat(name: str, plant: str) -> float | None:
    """N/m: the k_e_hat ``name`` is tuned with on the full dynamics, the shipped file's (its
    force gains are in its units; a tuned file carries it on); None on the ideal plant, where
    it is the scenario's (the paper's wall)."""
    spaces(plant)
    return full_gains(name).k_e_hat if plant == "full" else None


def default_scenario(plant: str, duration: float = 3.0) -> Scenario:
    """The tuning scenario of ``plant``."""
    return tuning_scenario(duration) if plant == "ideal" else tuning_scenario_full(duration)


@dataclass(frozen=True)
class Candidate:
    """One closed-loop evaluation: controller ``law`` with ``gains`` on ``plant`` in
    ``scenario`` (``projection``: the ideal plant's law variant; the full dynamics always run
    :func:`tdacm.experiments.scenarios.full_controller`, projection and law option on)."""

    law: str
    gains: dict[str, float]
    scenario: Scenario
    plant: str = "ideal"
    projection: bool = False


def evaluate(c: Candidate) -> float:
    """The cost of one candidate (module doc); deterministic."""
    sc = c.scenario
    if c.plant == "ideal":
        tr = run(make_controller(c.law, c.gains, projection=c.projection, k_e_hat=sc.k_e_hat),
                 sc)
        return cost(tr)
    if c.plant != "full":
        raise ValueError(f"plant must be one of {PLANTS}, got {c.plant!r}")
    tr = run_model(full_controller(c.law, gains=c.gains), sc, dynamics="full",
                   strains=TENDON_STRAINS)
    return cost(tr, peak_limit_N=SEED_CHAIN_LIMIT_N)


MapFn = Callable[[Callable[[Candidate], float], Sequence[Candidate]], list[float]]
"""map(evaluate, batch) -> costs in the batch's order (serial, a process pool, Dask)."""


def serial_map(fn: Callable[[Candidate], float], items: Sequence[Candidate]) -> list[float]:
    """The in-process :data:`MapFn`."""
    return [fn(c) for c in items]


def best_so_far(costs: Sequence[float]) -> list[float]:
    """The best cost after each trial."""
    return [float(x) for x in np.minimum.accumulate(np.asarray(costs, dtype=float))]


def converged(costs: Sequence[float], tol: float = CONVERGENCE_TOL,
              window: float = CONVERGENCE_WINDOW) -> dict[str, Any]:
    """The stopping rule on the trials' costs in order: with n trials, the best cost after
    trial n - ceil(window n) and after trial n; met when it moved by at most ``tol`` of the
    final best (relative). Fewer than 3 trials never meet it."""
    n = len(costs)
    if n < 3:
        return {"met": False, "n": n, "from_trial": 0, "best_before": math.nan,
                "best": math.nan, "moved": math.nan, "tol": tol}
    b = best_so_far(costs)
    k = n - math.ceil(window * n)  # trials before the window
    before, end = b[k - 1], b[-1]
    moved = abs(before - end) / abs(end) if end != 0.0 else (0.0 if before == end else math.inf)
    return {"met": bool(moved <= tol), "n": n, "from_trial": k, "best_before": before,
            "best": end, "moved": moved, "tol": tol}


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
    batch: int = 1
    sampler: str = "tpe"
    max_budget: int = 0

    @property
    def costs(self) -> list[float]:
        return [c for _, c in self.history]

    @property
    def convergence(self) -> dict[str, Any]:
        return converged(self.costs)

    def as_dict(self) -> dict[str, Any]:
        return {
            "plant": self.plant,
            "controller": self.controller, "best_gains": self.best_gains,
            "best_cost": self.best_cost, "default_cost": self.default_cost, "budget": self.budget,
            "seed": self.seed, "projection": self.projection, "batch": self.batch,
            "sampler": self.sampler, "max_budget": self.max_budget, "trials": len(self.history),
            "convergence": self.convergence,
            "best_so_far": best_so_far(self.costs),
            "history": [{"gains": g, "cost": c} for g, c in self.history],
        }


def study(name: str, seed: int, plant: str = "ideal", n_startup: int = 10) -> optuna.Study:
    """The seeded, in-memory Optuna study of controller ``name`` (module doc)."""
    with warnings.catch_warnings():  # multivariate TPE is flagged experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                             n_startup_trials=n_startup)
    s = optuna.create_study(direction="minimize", sampler=sampler,
                            study_name=f"tune_{plant}_{name}_{seed}")
    s.enqueue_trial(hand_gains(name, plant))
    return s


class LawStudy:
    """One law's study, run a batch at a time (ask, then tell in the same order)."""

    def __init__(self, name: str, budget: int, seed: int, scenario: Scenario, plant: str,
                 projection: bool, batch: int, max_budget: int | None, n_startup: int) -> None:
        if budget < 1 or batch < 1:
            raise ValueError(f"budget and batch must be >= 1, got {budget}, {batch}")
        self.name, self.budget, self.seed, self.plant = name, budget, seed, plant
        self.scenario, self.projection, self.batch = scenario, projection, batch
        self.cap = budget if max_budget is None else max(budget, max_budget)
        self.box = spaces(plant)[name]
        self.dists: dict[str, optuna.distributions.BaseDistribution] = {
            k: optuna.distributions.FloatDistribution(lo, hi, log=True)
            for k, (lo, hi) in self.box.items()}
        self.study = study(name, seed, plant, n_startup)
        self.history: list[tuple[dict[str, float], float]] = []
        self._asked: list[optuna.trial.Trial] = []

    def wants_more(self) -> bool:
        """Under the budget, or past it while the stopping rule is not met (up to the cap)."""
        n = len(self.history)
        if n < self.budget:
            return True
        return n < self.cap and not converged([c for _, c in self.history])["met"]

    def ask(self) -> list[Candidate]:
        """The next batch (empty when done)."""
        if not self.wants_more():
            return []
        limit = self.budget if len(self.history) < self.budget else self.cap
        self._asked = [self.study.ask(self.dists)
                       for _ in range(min(self.batch, limit - len(self.history)))]
        return [Candidate(self.name, {k: float(t.params[k]) for k in self.box}, self.scenario,
                          self.plant, self.projection) for t in self._asked]

    def tell(self, batch: Sequence[Candidate], costs: Sequence[float]) -> None:
        if len(costs) != len(self._asked) or len(batch) != len(self._asked):
            raise RuntimeError(f"{len(costs)} costs for {len(self._asked)} trials")
        for t, c, J in zip(self._asked, batch, costs, strict=True):
            self.study.tell(t, float(J))
            self.history.append((c.gains, float(J)))
        self._asked = []

    def result(self) -> TuneResult:
        h = self.history
        i = int(np.argmin([c for _, c in h]))
        return TuneResult(self.name, h[i][0], h[i][1], h[0][1], list(h), self.budget, self.seed,
                          self.projection, self.plant, self.batch, "tpe", self.cap)


def tune_many(
    names: Sequence[str], budget: int = 60, seed: int = 0, scenario: Scenario | None = None,
    projection: bool = False, plant: str = "ideal", batch: int = 8,
    map_fn: MapFn | None = None, max_budget: int | None = None, n_startup: int = 10,
    progress: Callable[[str, int, float], None] | None = None,
    on_round: Callable[[dict[str, TuneResult]], None] | None = None,
) -> dict[str, TuneResult]:
    """Tune every controller of ``names`` side by side, the same way (:func:`tune`): each
    round takes the next batch of every law still running and maps them together (so every
    law advances at the same pace and a pool is kept busy); each law's study sees only its own
    asks and tells, in the same order as alone, so its result is :func:`tune`'s.
    ``progress(name, i, J)`` after each trial, ``on_round(results so far)`` after each
    round."""
    sc = scenario or default_scenario(plant)
    mapper = map_fn or serial_map
    studies = [LawStudy(n, budget, seed, sc, plant, projection, batch, max_budget, n_startup)
               for n in names]
    while True:
        asked = [(st, st.ask()) for st in studies]
        asked = [(st, b) for st, b in asked if b]
        if not asked:
            break
        flat = [c for _, b in asked for c in b]
        costs = mapper(evaluate, flat)
        if len(costs) != len(flat):
            raise RuntimeError(f"map returned {len(costs)} costs for {len(flat)} trials")
        k = 0
        for st, b in asked:
            st.tell(b, costs[k:k + len(b)])
            if progress is not None:
                for i, J in enumerate(costs[k:k + len(b)]):
                    progress(st.name, len(st.history) - len(b) + i + 1, float(J))
            k += len(b)
        if on_round is not None:
            on_round({st.name: st.result() for st in studies})
    return {st.name: st.result() for st in studies}


def tune(
    name: str, budget: int = 60, seed: int = 0, scenario: Scenario | None = None,
    projection: bool = False, progress: Callable[[int, float], None] | None = None,
    plant: str = "ideal", batch: int = 8, map_fn: MapFn | None = None,
    max_budget: int | None = None, n_startup: int = 10,
) -> TuneResult:
    """Tune controller ``name`` with ``budget`` closed-loop evaluations (module doc) on
    ``plant``: 'ideal' (the velocity plant of the runner) or 'full' (the UAV + compliant arm +
    tendon motors of :func:`tdacm.experiments.compliant.run_model`, the law of
    :func:`~tdacm.experiments.scenarios.full_controller` with the tuned gains). ``batch``
    trials are asked, evaluated by ``map_fn`` (default in process) and told at a time;
    ``progress(i, J)`` after each trial. ``max_budget`` > ``budget``: past the budget, go on
    a batch at a time while the stopping rule (:func:`converged`) is not met, up to
    ``max_budget`` trials (None: stop at the budget). ``n_startup``: the trials (the hand-set
    one among them) before TPE models the others; the rest of them are random."""
    spaces(plant)[name]  # a clear error for an unknown plant or law
    cb = None if progress is None else (lambda _n, i, J: progress(i, J))
    return tune_many([name], budget, seed, scenario, projection, plant, batch, map_fn,
                     max_budget, n_startup, cb)[name]


def scenario_with(sc: Scenario, **kw: Any) -> Scenario:
    """dataclasses.replace, re-exported for the CLI."""
    return replace(sc, **kw)
