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

from dataclasses import FrozenInstanceError
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import ShapeError

Array = NDArray[np.float64]


def _six(kind: str, xi: ArrayLike) -> Array:
    a = np.asarray(xi, dtype=np.float64)
    if a.shape != (6,):
        raise ShapeError(f"{kind}: expected a (6,) vector, got shape {a.shape}")
    return a


def _part(kind: str, name: str, value: ArrayLike) -> Array:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3,):
        raise ShapeError(f"{kind}.{name}: expected a (3,) vector, got shape {a.shape}")
    return a


class _Spatial:
    """A spatial vector with an angular and a linear (3,) part (see the subclasses).

    It holds one owned, read-only (6,) [angular; linear] array; the parts are views of it. So a
    value read off the wire is one array made once and handed over (:meth:`adopt`, the 1 kHz
    wrench in ``schemas.codec``), and :meth:`as_vector` is one copy. Frozen: assigning an
    attribute raises ``dataclasses.FrozenInstanceError``.
    """

    __slots__ = ("_vec",)
    _vec: Array

    def __init__(self, angular: ArrayLike, linear: ArrayLike) -> None:
        kind = type(self).__name__
        # concatenate copies: the caller's arrays may change later
        six = np.concatenate((_part(kind, "angular", angular), _part(kind, "linear", linear)))
        six.setflags(write=False)
        _set_vec(self, six)

    @classmethod
    def adopt(cls, six: Array) -> Self:
        """From a new float64 (6,) [angular; linear] array that the caller hands over and keeps
        no other reference to: no copy, no shape check (the codec's decoders)."""
        obj = _new(cls)
        six.setflags(write=False)
        _set_vec(obj, six)  # the slot's own setter: this class refuses __setattr__
        return obj

    @property
    def angular(self) -> Array:
        """(3,) read-only: rad/s of a twist, the torque N m of a wrench."""
        return self._vec[:3]

    @property
    def linear(self) -> Array:
        """(3,) read-only: m/s of a twist, the force N of a wrench."""
        return self._vec[3:]

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __reduce__(self) -> tuple[Any, tuple[Array]]:
        return type(self).adopt, (self._vec.copy(),)

    @classmethod
    def from_vector(cls, xi: ArrayLike) -> Self:
        """From the (6,) [angular; linear] vector of the paper and :mod:`tdacm.se3`."""
        return cls.adopt(_six(cls.__name__, np.array(xi, dtype=np.float64)))  # a copy, owned

    @classmethod
    def from_linear_first(cls, v: ArrayLike) -> Self:
        """From a (6,) [linear; angular] vector (ROS arrays, Pinocchio ``Motion.vector``)."""
        a = _six(cls.__name__, v)
        return cls.adopt(np.concatenate((a[3:], a[:3])))

    @classmethod
    def zero(cls) -> Self:
        return cls.adopt(np.zeros(6))

    def as_vector(self) -> Array:
        """The (6,) [angular; linear] vector (a new, writable array)."""
        return self._vec.copy()

    def as_tuple(self) -> tuple[float, ...]:
        """The six [angular; linear] components as Python floats (for a wire encoder)."""
        return tuple(self._vec.tolist())

    def as_linear_first(self) -> Array:
        """The (6,) [linear; angular] vector of the libraries that order it so."""
        return np.concatenate((self.linear, self.angular))

    def is_finite(self) -> bool:
        return bool(np.isfinite(self._vec).all())

    def __eq__(self, other: Any) -> bool:
        # exact, part by part (NaN != NaN, as for floats); arrays make the generated __eq__ ambiguous
        return type(other) is type(self) and np.array_equal(self._vec, other._vec)

    __hash__ = None  # type: ignore[assignment]  # equal values hold arrays: not hashable

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(angular={self.angular.tolist()}, "
                f"linear={self.linear.tolist()})")


_new = object.__new__
_set_vec = _Spatial._vec.__set__  # type: ignore[attr-defined]


class Twist(_Spatial):
    """A twist ``[w; v]``: ``angular`` (3,) rad/s, ``linear`` (3,) m/s, both in the frame its
    holder names (a body twist in ``uav``, a camera twist in ``camera``)."""

    __slots__ = ()


class Wrench(_Spatial):
    """A wrench ``[m; f]``: ``angular`` (3,) the torque N m, ``linear`` (3,) the force N, in
    the frame its holder names (``ft`` from the sensor, ``tip`` after ``coAd``)."""

    __slots__ = ()

    @property
    def torque(self) -> Array:
        """N m, the angular part."""
        return self.angular

    @property
    def force(self) -> Array:
        """N, the linear part."""
        return self.linear


__all__ = ["Twist", "Wrench"]
