"""Metric conventions against closed forms (time integrals) and explicit sums (samples)."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm import metrics as met

TRAPZ_TOL = 1e-6
"""Relative error of the trapezoid rule on these smooth signals at 1 ms."""


def test_time_convention_closed_forms() -> None:
    t = np.linspace(0.0, 5.0, 5001)
    m = met.scalar_metrics(t, np.full_like(t, -0.3), "time")
    assert pytest.approx(0.3, rel=TRAPZ_TOL) == m.RMSE
    assert pytest.approx(0.0, abs=1e-9) == m.STD
    assert pytest.approx(0.3 * 5.0, rel=TRAPZ_TOL) == m.IAE
    assert pytest.approx(0.3 * 25.0 / 2.0, rel=TRAPZ_TOL) == m.ITAE
    x = 2.0 * np.sin(2 * np.pi * t)  # 5 whole periods
    m = met.scalar_metrics(t, x, "time")
    assert pytest.approx(2.0 / np.sqrt(2.0), rel=TRAPZ_TOL) == m.RMSE
    assert pytest.approx(5 * 2 * 2.0 * 2 / (2 * np.pi), rel=1e-5) == m.IAE  # int |2 sin| = 4/pi per s


def test_sample_convention_is_plain_sums() -> None:
    t = np.array([0.0, 0.5, 1.0, 2.0])
    x = np.array([1.0, -2.0, 0.0, 3.0])
    m = met.scalar_metrics(t, x, "samples")
    assert pytest.approx(np.sqrt(14 / 4)) == m.RMSE
    assert pytest.approx(np.std(x, ddof=1)) == m.STD
    assert pytest.approx(6.0) == m.IAE
    assert pytest.approx(0.5 * 2 + 2.0 * 3) == m.ITAE


def test_elementwise_pools_entries_and_skips_nan() -> None:
    t = np.linspace(0, 1, 11)
    E = np.tile([0.1, -0.2], (11, 1)).astype(float)
    E[3, 1] = np.nan
    m = met.elementwise_metrics(t, E, "samples")
    pooled = E[np.isfinite(E)]
    assert pytest.approx(np.sqrt(np.mean(pooled**2))) == m.RMSE
    assert pytest.approx(np.sum(np.abs(pooled))) == m.IAE
    both = met.all_error_metrics(t, E, np.zeros(11))
    assert set(both) == {"vision_norm", "vision_elementwise", "force"}


def test_paper_relations_hold_for_any_time_integral_set() -> None:
    rng = np.random.default_rng(0)
    t = np.linspace(0, 5, 2001)
    for _ in range(5):
        x = rng.normal(size=t.size).cumsum() * 0.01
        rel = met.paper_relations(met.scalar_metrics(t, x, "time"), 5.0)
        assert all(rel.values())
    # the paper's vision row of the proposed method violates IAE <= T RMSE
    rel = met.paper_relations(met.ErrorMetrics(RMSE=0.06, STD=0.05, IAE=11.60, ITAE=16.48), 5.0)
    assert not rel["IAE<=T*RMSE"]


def test_events_and_effort() -> None:
    t = np.linspace(0, 2, 2001)
    f = np.where(t > 0.5, 3.0 * (1 - np.exp(-(t - 0.5) / 0.1)), 0.0)
    assert met.first_contact_time(t, f) == pytest.approx(0.501, abs=1e-9)
    assert met.peak_contact_force(f) == pytest.approx(3.0, rel=1e-4)
    ts = met.settling_time(t, 3.0 - f, 0.15)  # within 5 %: 0.5 + 0.1 ln 20
    assert ts == pytest.approx(0.5 + 0.1 * np.log(20), abs=2e-3)
    assert met.settling_time(t, np.where(t < 1.99, 0.0, 1.0), 0.5) is None
    eff = met.control_effort(t, np.ones((t.size, 2)))
    assert eff["int_sq_time"] == pytest.approx(4.0) and eff["max_norm"] == pytest.approx(np.sqrt(2))
    m1 = met.test1_metrics(t, np.zeros((t.size, 6)), f, np.full_like(t, 3.0), t_switch=1.5,
                           window_s=0.5)
    assert m1["force_rel_error_after"] < 1e-3
