"""The tendon knee (tdacm.calibration.tendons) on synthetic winds: tension against pull from the
emulator's own cable law (tdacm.devices.odrive.tendon_tension: slack, then a spring), with
friction and noise; no knee (slack all the way, taut from the start); the straightness check;
the tendons.yaml round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdacm.calibration import tendons as tc
from tdacm.devices import odrive as od
from tdacm.errors import CalibrationError, ConfigError

R = 0.01  # m spool


def _wind(knee_m: float, k: float, x0: float, x1: float, n: int, rng: np.random.Generator,
          noise_N: float, friction_N: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """A slow wind from pull x0 to x1 (m): the motor's tension estimate through the cable law
    of a tendon whose knee is at ``knee_m`` (pretension 0 at slack = knee), plus drive
    friction and noise; samples in a jittered order, as torque reports arrive."""
    tendon = od.TendonParams(spool_radius=R, stiffness=k, damping=0.0, pretension=0.0,
                             slack=knee_m)
    x = np.linspace(x0, x1, n) + rng.normal(0.0, 2e-6, n)
    T = np.array([od.tendon_tension(od.motor_from_tendon(v, R), 0.0, tendon) for v in x])
    return x, T + friction_N + rng.normal(0.0, noise_N, n)


@pytest.mark.parametrize(("knee_m", "k", "noise_N"),
                         [(0.0031, 500.0, 0.0), (-0.0042, 500.0, 0.05), (0.0105, 2000.0, 0.1),
                          (0.0, 300.0, 0.2)])
def test_the_knee_is_found_where_the_cable_goes_taut(knee_m: float, k: float,
                                                     noise_N: float) -> None:
    rng = np.random.default_rng(7)
    x1 = knee_m + 4.5 / k  # wound until 4.5 N, as the procedure's default at 3 N pretension
    x, T = _wind(knee_m, k, knee_m - 0.006, x1, 400, rng, noise_N)
    fit = tc.find_knee(x, T)
    # within 0.2 mm (0.003 rev on a 10 mm spool; 0.1 mm without the noisiest case), and the
    # slope and slack level recovered
    assert fit.x0 == pytest.approx(knee_m, abs=2e-4 if noise_N > 0.1 else 1e-4)
    assert fit.stiffness_N_per_m == pytest.approx(k, rel=0.05)
    assert fit.slack_N == pytest.approx(0.2, abs=0.05)
    assert fit.rms_N == pytest.approx(noise_N, abs=0.02)
    assert fit.n_slack > 100 and fit.n_taut > 50
    # the order of the samples does not matter
    perm = rng.permutation(x.size)
    assert tc.find_knee(x[perm], T[perm]).x0 == pytest.approx(fit.x0, abs=1e-9)


def test_an_independent_fit_agrees() -> None:
    """The hinge against a brute-force scan of the knee on a 1 um grid (plain lstsq)."""
    rng = np.random.default_rng(11)
    x, T = _wind(0.002, 800.0, -0.004, 0.008, 300, rng, 0.1)
    grid = np.arange(-0.003, 0.007, 1e-6)
    sse = []
    for c in grid:
        A = np.column_stack([np.ones_like(x), np.maximum(0.0, x - c)])
        r = T - A @ np.linalg.lstsq(A, T, rcond=None)[0]
        sse.append(r @ r)
    assert tc.find_knee(x, T).x0 == pytest.approx(grid[int(np.argmin(sse))], abs=2e-6)


def test_no_knee_within_the_travel_is_refused() -> None:
    rng = np.random.default_rng(3)
    # the knee lies past the end of the wind: slack throughout, only friction and noise
    x, T = _wind(0.02, 500.0, -0.005, 0.01, 300, rng, 0.1)
    with pytest.raises(CalibrationError, match="stayed slack"):
        tc.find_knee(x, T)


def test_a_wind_taut_from_the_start_is_refused() -> None:
    rng = np.random.default_rng(5)
    x, T = _wind(-0.01, 500.0, -0.005, 0.004, 300, rng, 0.05)
    with pytest.raises(CalibrationError, match="taut when the wind began"):
        tc.find_knee(x, T)


def test_too_few_or_bad_samples_are_refused() -> None:
    with pytest.raises(CalibrationError, match="at least"):
        tc.find_knee(np.linspace(0, 1e-3, 5), np.zeros(5))
    x = np.linspace(0, 1e-2, 50)
    T = np.where(x > 5e-3, 500.0 * (x - 5e-3), 0.0)
    T[7] = np.nan
    with pytest.raises(CalibrationError, match="finite"):
        tc.find_knee(x, T)
    T[7] = 0.0
    with pytest.raises(CalibrationError, match="did not move"):
        tc.find_knee(np.zeros(50), T)


def test_straightness() -> None:
    L = 0.4
    T = np.eye(4)
    T[0, 3] = L
    assert tc.straightness(T, L) == pytest.approx((0.0, 0.0), abs=1e-9)
    a = math.radians(5.0)  # bent about z by 5 deg, tip moved sideways by 17 mm
    T[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = (L * math.sin(a) / a, L * (1 - math.cos(a)) / a, 0.0)
    bend, off = tc.straightness(T, L)
    assert bend == pytest.approx(5.0, abs=1e-9)
    assert off == pytest.approx(math.hypot(T[0, 3] - L, T[1, 3]), abs=1e-12)


def test_tendons_yaml_round_trip_and_bad_files() -> None:
    cal = tc.TendonCalibration(node_ids=(0, 1, 2, 3), zero_rev=(0.05, -0.1, 0.2, 0.0),
                               direction=(1, -1, 1, 1), spool_radius=0.01, pretension_N=3.0,
                               pretension_pull_m=(0.006, 0.0061, 0.0059, 0.006),
                               stiffness_N_per_m=(500.0, 498.0, 505.0, 501.0))
    assert tc.from_yaml(tc.to_yaml(cal)) == cal
    with pytest.raises(ConfigError, match="missing keys"):
        tc.from_yaml("node_ids: [0]\n")
    with pytest.raises(ConfigError, match="zero_rev has 3 values"):
        tc.from_yaml(tc.to_yaml(cal).replace("zero_rev: [0.05, ", "zero_rev: ["))
    with pytest.raises(ConfigError, match="direction"):
        tc.from_yaml(tc.to_yaml(cal).replace("direction: [1, -1", "direction: [2, -1"))
