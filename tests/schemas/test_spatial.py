"""tdacm.spatial: Twist and Wrench name their parts, in the paper's [angular; linear] order.

The order is checked against independent statements of the convention: tdacm.se3's hat
(``hat([w; v]) = [[w~, v], [0, 0]]``), the paper's ``f_n = Q F`` with ``Q = [0, 0, 0, 0, 0, 1]``
(the force's z is the last entry), and the power pairing ``<F, V> = m . w + f . v``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tdacm import se3
from tdacm.control.linalg import Q_NORMAL
from tdacm.errors import ShapeError
from tdacm.spatial import Twist, Wrench

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
ANY = st.floats(width=64)  # NaN and infinities too: the types carry what they are given
SIX = arrays(np.float64, (6,), elements=FINITE)


@given(SIX)
def test_vector_round_trips_bit_exact(xi: np.ndarray) -> None:
    for cls in (Twist, Wrench):
        v = cls.from_vector(xi)
        np.testing.assert_array_equal(v.as_vector(), xi)
        np.testing.assert_array_equal(cls.from_linear_first(v.as_linear_first()).as_vector(), xi)
        assert cls.from_vector(v.as_vector()) == v


@given(arrays(np.float64, (6,), elements=ANY))
def test_nonfinite_values_are_carried_not_rejected(xi: np.ndarray) -> None:
    w = Wrench.from_vector(xi)
    assert w.as_vector().tobytes() == xi.tobytes()  # NaN payloads too
    assert w.is_finite() == bool(np.isfinite(xi).all())


def test_parts_follow_the_paper_order() -> None:
    w_ang, v_lin = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, 3.0])
    tw = Twist(angular=w_ang, linear=v_lin)
    H = se3.hat(tw.as_vector())
    np.testing.assert_array_equal(H[:3, :3], se3.skew(w_ang))  # angular: the rotation block
    np.testing.assert_array_equal(H[:3, 3], v_lin)             # linear: the translation column
    np.testing.assert_array_equal(tw.as_linear_first(), [1.0, 2.0, 3.0, 0.1, -0.2, 0.3])
    F = Wrench(angular=[0.01, 0.02, 0.03], linear=[0.5, -0.5, -2.5])
    assert float(Q_NORMAL @ F.as_vector()) == -2.5               # f_n = Q F: the force's z
    np.testing.assert_array_equal(F.torque, [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(F.force, [0.5, -0.5, -2.5])
    power = float(F.as_vector() @ tw.as_vector())
    assert power == pytest.approx(float(F.torque @ w_ang + F.force @ v_lin), rel=1e-15)


def test_coadjoint_maps_the_wrench_as_se3_does() -> None:
    # the wrench dual of a twist: <coAd(g) F, Ad(g) xi> = <F, xi> for the vector of the types
    rng = np.random.default_rng(7)
    g = se3.exp_se3(rng.normal(size=6))
    tw, F = Twist.from_vector(rng.normal(size=6)), Wrench.from_vector(rng.normal(size=6))
    lhs = (se3.coAd(g) @ F.as_vector()) @ (se3.Ad(g) @ tw.as_vector())
    assert lhs == pytest.approx(float(F.as_vector() @ tw.as_vector()), rel=1e-12)


@pytest.mark.parametrize("bad", [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), [[1.0, 2.0, 3.0]], 1.0])
def test_a_part_of_the_wrong_shape_says_what_came(bad: object) -> None:
    with pytest.raises(ShapeError, match=r"Twist\.linear: expected a \(3,\) vector, got shape"):
        Twist(angular=np.zeros(3), linear=bad)  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match=r"Wrench\.angular: expected a \(3,\) vector"):
        Wrench(angular=bad, linear=np.zeros(3))  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [0, 3, 5, 7, 12])
def test_a_vector_of_the_wrong_length_says_what_came(n: int) -> None:
    with pytest.raises(ShapeError, match=rf"Wrench: expected a \(6,\) vector, got shape \({n},\)"):
        Wrench.from_vector(np.zeros(n))
    with pytest.raises(ShapeError, match=r"Twist: expected a \(6,\) vector"):
        Twist.from_linear_first(np.zeros(n))


def test_values_are_immutable_and_owned() -> None:
    src = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    tw = Twist.from_vector(src)
    src[:] = 0.0  # the caller's array changes later: the twist does not
    np.testing.assert_array_equal(tw.as_vector(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    with pytest.raises(ValueError, match="read-only"):
        tw.angular[0] = 9.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        tw.linear = np.zeros(3)  # type: ignore[misc]
    out = tw.as_vector()
    out[0] = 9.0  # as_vector hands out a new array
    assert tw.angular[0] == 1.0


def test_twist_and_wrench_are_different_types() -> None:
    xi = np.arange(6.0)
    assert Twist.from_vector(xi) != Wrench.from_vector(xi)
    assert Twist.zero() == Twist.from_vector(np.zeros(6))
    assert repr(Wrench.zero()) == "Wrench(angular=[0.0, 0.0, 0.0], linear=[0.0, 0.0, 0.0])"
