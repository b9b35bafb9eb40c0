"""The force loop's per-wrench fast path: one-entry memos matched by identity, and a cheap
``dataclasses.replace`` for the frozen state records.

The controller steps at the wrench rate (1 kHz) on inputs most of which change at the lines,
vehicle or arm rate (30-100 Hz): the core hands the law the *same* arrays (L, J_t, e_s, ...)
until one of those events replaces them (``tdacm.control.core.Geometry``). What a step derives
from those arrays alone (pseudo-inverses, lambda_1, shaped errors, validation) is kept here,
keyed by the identity of the objects it was computed from, and reused while they are the same
objects. A hit returns exactly what the computation would give (the arrays are never written:
the core makes them read-only), so the outputs stay bit-identical; a miss only costs time.

The memo holds its key's objects, so an id cannot be reused by another object while the entry
lives. ``CACHE = False`` turns every memo off (tests compare both ways).

:func:`evolve` is ``dataclasses.replace`` without the generic machinery (about 10 us a call
on a 17-field record, several calls per wrench), for dataclasses whose ``__init__`` only
stores its fields (no ``__post_init__``, no ``init=False`` fields): the result is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from operator import is_
from typing import Any, Generic, TypeVar

T = TypeVar("T")
D = TypeVar("D")

CACHE = True
"""False: every :class:`Last` recomputes (for tests that compare cached with fresh steps)."""


class Last(Generic[T]):
    """The last ``(key, value)``: ``get(key, make)`` returns the value while every object of
    ``key`` (a tuple) is the one it was made from, else ``make()`` (and keeps it)."""

    __slots__ = ("entry",)

    def __init__(self) -> None:
        self.entry: tuple[tuple[Any, ...], T] | None = None

    def get(self, key: tuple[Any, ...], make: Callable[[], T]) -> T:
        e = self.entry  # one read: another thread may replace the entry meanwhile
        if e is not None and CACHE:
            k = e[0]
            if len(k) == len(key) and all(map(is_, k, key)):
                return e[1]
        value = make()
        self.entry = (key, value)
        return value

    def clear(self) -> None:
        self.entry = None


def evolve(obj: D, **changes: Any) -> D:
    """``dataclasses.replace(obj, **changes)`` for a dataclass whose ``__init__`` only stores
    its fields (frozen or not) and keeps no cached properties: a copy of its fields with
    ``changes`` set. No checks: the names must be fields."""
    new = object.__new__(type(obj))
    d = new.__dict__
    d.update(obj.__dict__)
    d.update(changes)
    return new
