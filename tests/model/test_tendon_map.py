"""The tendon service's tendon map (tdacm.tendons.TendonModel): its Jacobian against finite
differences of the pulls, and the Gauss-Newton estimate recovering the bending strains and
rates a tendon drive sets (the numbers the service reports on arm/state)."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm.control.linalg import DLS_DAMPING, dls
from tdacm.tendons import TendonModel


@pytest.fixture(scope="module")
def tm() -> TendonModel:
    return TendonModel("seed", None)


def test_dls_is_the_min_norm_solution_up_to_its_damping() -> None:
    rng = np.random.default_rng(3)
    J, y = rng.normal(size=(4, 7)), rng.normal(size=4)
    x = dls(J, y)
    ref = np.linalg.lstsq(J, y, rcond=None)[0]  # min-norm for a wide J of full row rank
    assert np.abs(x - ref).max() <= 1e-5 * np.abs(ref).max()


def test_jacobian_matches_finite_differences(tm: TendonModel) -> None:
    q = np.zeros(tm.n_q)
    q[tm.coords] = (2.0, -1.5)
    J = tm.jacobian(q)
    h = 1e-6
    fd = np.stack([(tm.pulls(q + h * e) - tm.pulls(q - h * e)) / (2 * h)
                   for e in np.eye(tm.n_q)], axis=1)
    assert np.abs(J - fd).max() <= 1e-6 * max(1.0, np.abs(J).max())


def test_estimate_recovers_bending_from_pulls(tm: TendonModel) -> None:
    q_true = np.zeros(tm.n_q)
    q_true[tm.coords] = (3.0, -2.0)  # 1/m
    qd_true = np.zeros(tm.n_q)
    qd_true[tm.coords] = (0.5, 0.25)  # 1/(m s)
    pull = tm.pulls(q_true)
    vel = tm.jacobian(q_true) @ qd_true
    q = np.zeros(tm.n_q)
    for _ in range(8):  # one step per service tick; it converges from the straight arm
        q, q_dot = tm.estimate(q, pull, vel)
    other = np.setdiff1d(np.arange(tm.n_q), tm.coords)
    assert np.all(q[other] == 0.0) and np.all(q_dot[other] == 0.0)
    assert np.abs(q - q_true).max() <= 1e-6 * np.abs(q_true).max()
    # the rates come from one solve, not iterated: the plain least squares of the tall J
    # (4 tendons, 2 strains), exact; dls's damping would shrink them by sigma^2 / (sigma^2 +
    # DLS_DAMPING), 0.8 % on the seed arm (sigma^2 = 1.28e-4 m^2)
    assert np.abs(q_dot - qd_true).max() <= 1e-9 * np.abs(qd_true).max()
    s2 = np.linalg.svd(tm.jacobian(q_true)[:, tm.coords], compute_uv=False) ** 2
    damped = dls(tm.jacobian(q)[:, tm.coords], vel)
    assert np.abs(damped - qd_true[tm.coords]).max() > 0.005 * np.abs(qd_true).max()
    assert np.abs(damped - s2[0] / (s2[0] + DLS_DAMPING) * qd_true[tm.coords]).max() <= \
        1e-9 * np.abs(qd_true).max()
