"""Theta, sat and sig against independent closed forms (eq:theta_FNFTSM, eq:sat_s, eq:theta_lb2)."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm.control.shaping import Theta, ThetaParams, sat, sig
from tdacm.errors import ConfigError

REL_TOL = 1e-12
"""Relative tolerance between the log-domain Theta and the direct formula (a few ulp)."""


def _theta_direct(e: np.ndarray, p: ThetaParams) -> np.ndarray:
    r = np.linalg.norm(e)
    qj = p.Qexp * p.J
    bracket = p.C1 * r ** ((p.M - 1) / qj) + p.C2 * r ** ((p.N - 1) / qj)
    return bracket**qj * e + np.abs(e) ** p.J * np.sign(e)


@pytest.mark.parametrize(
    "p",
    [
        ThetaParams(),
        ThetaParams(C1=2.0, C2=0.3, M=2.0, N=0.2, J=0.7, Qexp=1.5),
        ThetaParams(C1=0.5, C2=4.0, M=1.1, N=0.9, J=1.3, Qexp=0.8),
    ],
)
def test_theta_matches_direct_formula(p: ThetaParams) -> None:
    rng = np.random.default_rng(1)
    for scale in (1e-6, 1e-2, 1.0, 30.0):
        e = scale * rng.normal(size=6)
        np.testing.assert_allclose(Theta(e, p), _theta_direct(e, p), rtol=REL_TOL)


def test_theta_is_odd_zero_at_origin_and_scalar() -> None:
    p = ThetaParams(C1=1.5, C2=0.7, M=1.4, N=0.3, J=0.8, Qexp=1.2)
    e = np.array([0.3, -0.1, 0.02])
    np.testing.assert_array_equal(Theta(-e, p), -Theta(e, p))
    np.testing.assert_array_equal(Theta(np.zeros(4), p), np.zeros(4))
    assert float(Theta(0.0, p)) == 0.0
    # scalar: (C1|e|^(M-1)/QJ + C2|e|^(N-1)/QJ)^QJ e + sig^J(e)
    x = -0.8
    qj = 1.2 * 0.8
    ref = (1.5 * 0.8 ** (0.4 / qj) + 0.7 * 0.8 ** (-0.7 / qj)) ** qj * x - 0.8**0.8
    assert float(Theta(x, p)) == pytest.approx(ref, rel=REL_TOL)
    # tiny errors stay finite and vanish (N > 0)
    assert abs(float(Theta(1e-300, p))) < 1e-100


@pytest.mark.parametrize("qj_pair", [(1.0, 1.0), (1.5, 1.0), (2.0, 0.9)])
def test_theta_lower_bound_eq_theta_lb2(qj_pair: tuple[float, float]) -> None:
    """e Theta(e) >= C1^QJ |e|^(M+1) + C2^QJ |e|^(N+1) + |e|^(J+1) when QJ >= 1."""
    Qexp, J = qj_pair
    p = ThetaParams(C1=1.3, C2=0.6, M=1.7, N=0.4, J=J, Qexp=Qexp)
    qj = Qexp * J
    for e in np.geomspace(1e-5, 1e2, 50):
        lhs = e * float(Theta(e, p))
        rhs = p.C1**qj * e ** (p.M + 1) + p.C2**qj * e ** (p.N + 1) + e ** (J + 1)
        assert lhs >= rhs * (1 - 1e-12)


def test_sat_piecewise() -> None:
    e = np.array([-3.0, -0.5, -0.1, 0.0, 0.05, 0.5, 2.0])
    delta = 0.5
    expected = [-1.0, -1.0, -0.2, 0.0, 0.1, 1.0, 1.0]
    np.testing.assert_allclose(sat(e, delta), expected, rtol=0, atol=1e-15)
    assert float(sat(0.25, 0.5)) == 0.5
    with pytest.raises(ConfigError):
        sat(e, 0.0)


def test_sig() -> None:
    np.testing.assert_allclose(sig([-4.0, 0.0, 9.0], 0.5), [-2.0, 0.0, 3.0])


@pytest.mark.parametrize(
    "kw", [{"M": 1.0}, {"N": 1.0}, {"N": 0.0}, {"J": 0.0}, {"Qexp": -1.0}, {"C1": 0.0}]
)
def test_theta_params_validated(kw: dict) -> None:
    with pytest.raises(ConfigError):
        ThetaParams(**kw)


def test_scalar_shapers_equal_the_array_ones_bit_for_bit() -> None:
    """Theta_scalar and sat_scalar (the force channel's per-wrench path) give float(Theta(e))
    and float(sat(e)) exactly, over magnitudes from 1e-12 to 1e3, signed zeros and the
    extremes."""
    import math

    from tdacm.control.shaping import Theta_scalar, sat_scalar

    rng = np.random.default_rng(7)
    xs = [*(rng.standard_normal(3000) * 10.0 ** rng.integers(-12, 4, 3000)), 0.0, -0.0,
          1e-300, -5e-324, 1e150]
    for p in (ThetaParams(C1=1.0, C2=2.0, M=1.2, N=0.7), ThetaParams(C1=0.3, C2=1.7, M=2.5,
                                                                     N=0.3, J=1.3, Qexp=0.7)):
        for x in xs:
            with np.errstate(over="ignore"):  # inf at the extremes, in both alike
                a, b = float(Theta(float(x), p)), Theta_scalar(float(x), p)
            assert a == b and math.copysign(1.0, a) == math.copysign(1.0, b), (p, x)
    for d in (0.2, 3e-7):
        for x in xs:
            assert sat_scalar(float(x), d) == float(sat(float(x), d))
