"""Output pacing (tdacm.control.pacing): the rate on stamp time, changes at once, clock resets."""

from __future__ import annotations

import pytest

from tdacm.control.pacing import Pacer
from tdacm.errors import ConfigError

MS = 1_000_000


def _published(p: Pacer, stamps_ms: list[int], kinds: list[object] | None = None) -> list[int]:
    kinds = kinds or [None] * len(stamps_ms)
    return [t for t, k in zip(stamps_ms, kinds, strict=True) if p.due(t * MS, k)]


def test_zero_rate_publishes_every_sample() -> None:
    p = Pacer(0.0)
    assert _published(p, [0, 1, 1, 2, 3]) == [0, 1, 1, 2, 3]
    assert p.skipped == 0


def test_the_schedule_keeps_the_rate_on_inputs_that_do_not_divide_the_period() -> None:
    p = Pacer(200.0)  # 5 ms
    stamps = list(range(0, 1000, 2))  # 500 Hz wrenches for 1 s
    out = _published(p, stamps)
    assert out[:5] == [0, 6, 10, 16, 20]
    assert len(out) == 200  # the rate on average, not 1 / 6 ms
    assert p.skipped == len(stamps) - 200


def test_a_change_of_kind_goes_out_at_once_and_restarts_the_schedule() -> None:
    p = Pacer(100.0)  # 10 ms
    kinds: list[object] = ["run"] * 5 + ["safe"] * 10
    out = _published(p, list(range(0, 15)), kinds)
    assert out == [0, 5]  # the safe command at 5 ms, then none until 15 ms
    assert p.due(15 * MS, "safe")  # 5 + 10 ms


def test_a_gap_restarts_the_schedule_on_the_next_sample() -> None:
    p = Pacer(100.0)
    assert _published(p, [0, 4, 37, 41, 47, 50]) == [0, 37, 47]


def test_a_clock_reset_restarts_the_schedule() -> None:
    p = Pacer(100.0)
    assert _published(p, [1000, 1005, 1010, 3, 8, 13]) == [1000, 1010, 3, 13]


def test_a_negative_rate_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        Pacer(-1.0)
