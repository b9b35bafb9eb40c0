"""Twists and wrenches as small types with named parts, in the paper's [angular; linear] order.

The paper writes a twist ``varrho = [varrho_a; varrho_l]`` (angular, then linear; the text that
defines ``varrho`` before ``eq:twist_equation``) and the F/T wrench ``F_f`` dually as
``[m; f]``: ``f_n = Q F_t`` with ``Q = [0, 0, 0, 0, 0, 1]`` picks the force's z component
(``eq:error_main``'s ``f_n``). :mod:`tdacm.se3` uses the same order. Other libraries (ROS
``geometry_msgs`` arrays, Pinocchio's ``Motion.vector``) put the linear part first:
:meth:`Twist.as_linear_first` / :meth:`Twist.from_linear_first` are the one conversion.

The parts are read-only float64 (3,) arrays, so a value cannot change under a holder. Shapes are
checked (a ``ShapeError`` says what was expected and what came); finiteness is not, because a
non-finite value is a fault that a supervisor must see, not an exception in the middle of
decoding it (``schemas.codec`` checks finiteness at the wire, unless told not to).

>>> import numpy as np
>>> w = Wrench.from_vector(np.array([0.1, 0.2, 0.3, 1.0, 2.0, 3.0]))
>>> w.linear.tolist(), w.angular.tolist()
([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
>>> Twist(angular=(0, 0, 1), linear=(1, 0, 0)).as_linear_first().tolist()
[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import ShapeError

Array = NDArray[np.float64]


def _part(kind: str, name: str, value: ArrayLike) -> Array:
    a = np.array(value, dtype=np.float64)  # a copy: the caller's array may change later
    if a.shape != (3,):
        raise ShapeError(f"{kind}.{name}: expected a (3,) vector, got shape {a.shape}")
    a.flags.writeable = False
    return a


def _six(kind: str, xi: ArrayLike) -> Array:
    a = np.asarray(xi, dtype=np.float64)
    if a.shape != (6,):
        raise ShapeError(f"{kind}: expected a (6,) vector, got shape {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class _Spatial:
    """A spatial vector with an angular and a linear (3,) part (see the subclasses)."""

    angular: Array
    linear: Array

    def __post_init__(self) -> None:
        kind = type(self).__name__
        object.__setattr__(self, "angular", _part(kind, "angular", self.angular))
        object.__setattr__(self, "linear", _part(kind, "linear", self.linear))

    @classmethod
    def from_vector(cls, xi: ArrayLike) -> Self:
        """From the (6,) [angular; linear] vector of the paper and :mod:`tdacm.se3`."""
        a = _six(cls.__name__, xi)
        return cls(angular=a[:3], linear=a[3:])

    @classmethod
    def from_linear_first(cls, v: ArrayLike) -> Self:
        """From a (6,) [linear; angular] vector (ROS arrays, Pinocchio ``Motion.vector``)."""
        a = _six(cls.__name__, v)
        return cls(angular=a[3:], linear=a[:3])

    @classmethod
    def zero(cls) -> Self:
        return cls(angular=np.zeros(3), linear=np.zeros(3))

    def as_vector(self) -> Array:
        """The (6,) [angular; linear] vector (a new, writable array)."""
        return np.concatenate((self.angular, self.linear))

    def as_linear_first(self) -> Array:
        """The (6,) [linear; angular] vector of the libraries that order it so."""
        return np.concatenate((self.linear, self.angular))

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.angular).all() and np.isfinite(self.linear).all())

    def __eq__(self, other: Any) -> bool:
        # exact, part by part (NaN != NaN, as for floats); arrays make the generated __eq__ ambiguous
        return (type(other) is type(self) and np.array_equal(self.angular, other.angular)
                and np.array_equal(self.linear, other.linear))

    __hash__ = None  # type: ignore[assignment]  # equal values hold arrays: not hashable

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(angular={self.angular.tolist()}, "
                f"linear={self.linear.tolist()})")


@dataclass(frozen=True, eq=False, repr=False)
class Twist(_Spatial):
    """A twist ``[w; v]``: ``angular`` (3,) rad/s, ``linear`` (3,) m/s, both in the frame its
    holder names (a body twist in ``uav``, a camera twist in ``camera``)."""


@dataclass(frozen=True, eq=False, repr=False)
class Wrench(_Spatial):
    """A wrench ``[m; f]``: ``angular`` (3,) the torque N m, ``linear`` (3,) the force N, in
    the frame its holder names (``ft`` from the sensor, ``tip`` after ``coAd``)."""

    @property
    def torque(self) -> Array:
        """N m, the angular part."""
        return self.angular

    @property
    def force(self) -> Array:
        """N, the linear part."""
        return self.linear


__all__ = ["Twist", "Wrench"]
