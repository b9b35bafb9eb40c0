"""The equal-tuning procedure (tdacm.experiments.tune): its cost on known traces, and the search
on both plants (short runs)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tdacm.control.gains import gains_model
from tdacm.experiments import scenarios as scn
from tdacm.experiments import tune as tun
from tdacm.experiments.runner import Trace


def _trace(e_s: np.ndarray, e_f: np.ndarray, f_n: np.ndarray, diverged: bool = False) -> Trace:
    K = e_s.size
    t = 1e-3 * np.arange(K)
    z = np.zeros(K)
    return Trace(t=t, f_dn=f_n + e_f, p_cam_d=np.zeros((K, 3)), s_d=np.zeros((K, 6)),
                 diverged=diverged, E_s=np.zeros((K, 6)), e_s_norm=e_s, f_n=f_n, f_n_meas=f_n,
                 e_f=e_f, V_cmd=np.zeros((K, 6)), p_cam=np.zeros((K, 3)), pen=z,
                 n_lines=z + 3, damped=np.zeros(K, dtype=bool), Delta_hat_f=z,
                 Delta_hat_s_norm=z, s=np.zeros((K, 6)))


def test_cost_of_a_converged_run_is_the_scaled_rmse_sum() -> None:
    K = 1001
    tr = _trace(np.full(K, 0.02), np.full(K, 0.3), np.full(K, 2.0))
    # RMSE 0.02 / 0.01 + 0.3 N / 0.1 N; the peak 2 N is under twice the reference's 2.3 N
    assert np.isclose(tun.cost(tr), 2.0 + 3.0)


def test_a_diverged_run_costs_less_the_longer_it_lasted() -> None:
    K = 1000
    e = np.full(K, 0.05)
    e[:20] = np.nan  # no features delivered yet
    early, late = e.copy(), e.copy()
    early[250:] = 1.5  # the runners hold the sample that crossed the bound
    late[750:] = 1.5
    c_early = tun.cost(_trace(early, np.zeros(K), np.zeros(K), diverged=True))
    c_late = tun.cost(_trace(late, np.zeros(K), np.zeros(K), diverged=True))
    assert np.isclose(c_early, 1e3 + 0.75e3)
    assert np.isclose(c_late, 1e3 + 0.25e3)
    f = np.zeros(K)
    f[600:] = 600.0  # a force past the bound stops it too
    assert np.isclose(tun.cost(_trace(np.full(K, 0.05), np.zeros(K), f, diverged=True)), 1400.0)


def test_the_search_is_deterministic_and_never_worse_than_the_defaults() -> None:
    sc = scn.tuning_scenario(0.3)
    a = tun.tune("pd_pi", budget=6, seed=3, scenario=sc)
    b = tun.tune("pd_pi", budget=6, seed=3, scenario=sc)
    assert a.history == b.history and len(a.history) == 6
    assert a.best_cost <= a.default_cost
    assert a.best_cost == min(c for _, c in a.history)
    for k, v in a.best_gains.items():
        lo, hi = tun.SPACES["pd_pi"][k]
        assert lo <= v <= hi


def test_the_search_runs_on_the_full_dynamics() -> None:
    sc = replace(scn.tuning_scenario(0.2))
    r = tun.tune("pd_pi", budget=2, seed=0, scenario=sc, plant="full")
    assert r.plant == "full" and len(r.history) == 2
    assert np.isfinite(r.best_cost)


def test_the_stopping_rule_reads_the_best_cost_over_the_last_third() -> None:
    # 9 trials: the window is trials 7-9, compared with the best after trial 6
    flat = [50.0, 30.0, 20.0, 20.5, 19.9, 10.0, 12.0, 9.9, 11.0]
    cv = tun.converged(flat)
    assert cv["met"] and cv["from_trial"] == 6 and np.isclose(cv["moved"], 0.1 / 9.9)
    falling = [*flat[:-1], 9.0]  # 10 -> 9 in the window: 11 % of 9
    cv = tun.converged(falling)
    assert not cv["met"] and np.isclose(cv["moved"], 1.0 / 9.0)
    assert not tun.converged([1.0, 1.0])["met"]
    assert tun.best_so_far([3.0, 4.0, 2.0, 5.0]) == [3.0, 3.0, 2.0, 2.0]


def test_the_full_dynamics_boxes_hold_the_hand_gains() -> None:
    for name in scn.CONTROLLERS:
        g = scn.full_gains(name)
        box = tun.spaces("full")[name]
        assert set(box) == set(tun.SPACES[name]) == set(gains_model(name).tuned)
        hand = tun.hand_gains(name, "full")
        for k, v in g.gains.items():
            lo, hi = box[k]
            if v > 0.0:
                assert lo < v < hi and np.isclose(np.sqrt(lo * hi), v) and hand[k] == v
            else:  # a zero gain sits at its box's floor
                assert hand[k] == lo <= 1e-4


def test_past_the_budget_the_search_goes_on_until_the_rule_holds() -> None:
    sc = scn.tuning_scenario(0.2)
    r = tun.tune("pd_pi", budget=3, seed=0, scenario=sc, batch=1, max_budget=9, n_startup=2)
    assert 3 <= len(r.history) <= 9
    met = [tun.converged(r.costs[:n])["met"] for n in range(3, len(r.history) + 1)]
    # it stopped at the first trial count past the budget where the rule held, or at the cap
    assert (met[-1] and not any(met[:-1])) or (len(r.history) == 9 and not any(met))
    assert r.convergence == tun.converged(r.costs)


def test_laws_tuned_side_by_side_get_the_results_they_get_alone() -> None:
    sc = scn.tuning_scenario(0.2)
    kw = dict(budget=4, seed=2, scenario=sc, batch=2, n_startup=2)
    rounds: list[dict[str, int]] = []
    both = tun.tune_many(["pd_pi", "cismc"], on_round=lambda r: rounds.append(
        {k: len(v.history) for k, v in r.items()}), **kw)  # type: ignore[arg-type]
    assert rounds == [{"pd_pi": 2, "cismc": 2}, {"pd_pi": 4, "cismc": 4}]
    for name in ("pd_pi", "cismc"):
        assert both[name].history == tun.tune(name, **kw).history  # type: ignore[arg-type]
