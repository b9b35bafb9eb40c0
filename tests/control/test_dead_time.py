"""The twin's loop delay: a dead time that follows a schedule, and the schedule a log gives.

``DeadTime`` with a schedule delays each sample by the piece in force when it was put, in put
order (a queue); ``score.loop_delay_ms`` recovers a delay that changes between windows from
the commanded and the measured strain rates; a one-piece schedule is the fixed dead time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from schemas import arm_pb2
from services.experiments.run import experiment_square
from services.experiments.score import delay_schedule_s, loop_delay_ms
from tdacm.errors import ConfigError
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import DeadTime

SCHEDULE = ((0.0, 0.010), (0.5, 0.030), (1.0, 0.005))


def _delay(t: float) -> float:
    return 0.010 if t < 0.5 else (0.030 if t < 1.0 else 0.005)


def test_scheduled_dead_time_delays_each_sample_by_its_piece_in_put_order() -> None:
    d: DeadTime[float] = DeadTime(0.2, -1.0, SCHEDULE)  # the fixed 0.2 s is replaced
    got = []
    for k in range(1500):
        t = k * 1e-3
        d.put(t, t)
        got.append((t, d.get(t)))
    out = np.array(got)
    assert np.all(np.diff(out[:, 1]) >= 0.0)  # never out of order
    for t, x in got:
        # the newest sample whose release (put time + its delay) has come, or one still
        # waiting behind an older sample: at most that new, never newer
        released = [k * 1e-3 for k in range(1500) if k * 1e-3 + _delay(k * 1e-3) <= t + 1e-12]
        assert x <= (released[-1] if released else -1.0) + 1e-12
        if released and t < 1.0:  # the delay only grew so far: exactly the released one
            assert x == pytest.approx(released[-1])
    # 10 -> 30 ms at 0.5 s: nothing new for 20 ms; 30 -> 5 ms at 1.0 s: the queue drains the
    # 30 ms samples first, then runs 5 ms behind
    x_at = out[:, 1]  # index k: the sample delivered at t = k ms
    assert x_at[509] == x_at[529] == pytest.approx(0.499) and x_at[530] == pytest.approx(0.5)
    assert x_at[1020] == pytest.approx(0.990) and x_at[1028] == pytest.approx(0.998)
    assert x_at[1029] == pytest.approx(1.024)  # 0.999 out, and every 5 ms sample behind it
    assert x_at[1200] == pytest.approx(1.195)
    assert d.delay_at(-1.0) == 0.010 and d.delay_at(0.75) == 0.030


def _arm_msgs(lags_ms: list[int], window_s: float = 2.0) -> tuple[list, list]:
    """Commanded strain rates (a random smooth signal, 1 kHz) and the arm's, each window's
    lag late."""
    rng = np.random.default_rng(3)
    n = int(len(lags_ms) * window_s * 1000) + 600
    u = np.convolve(rng.normal(0.0, 1.0, (n + 200)), np.ones(50) / 50, "valid")[:n]
    t0 = 5_000_000_000
    cmd, st = [], []
    for k in range(n):
        c = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE)
        c.header.stamp_ns = t0 + k * 1_000_000
        c.values.extend([float(u[k]), -float(u[k])])
        cmd.append(c)
        lag = lags_ms[min(int(k / (window_s * 1000)), len(lags_ms) - 1)]
        s = arm_pb2.ArmState()
        s.header.stamp_ns = c.header.stamp_ns
        v = float(u[k - lag]) if k >= lag else 0.0
        s.q_dot.extend([v, -v])
        st.append(s)
    return cmd, st


def test_loop_delay_schedule_recovers_a_delay_that_changes_between_windows() -> None:
    lags = [10, 12, 35, 35, 20]
    cmd, st = _arm_msgs(lags)
    t0 = cmd[0].header.stamp_ns - 1_000_000_000  # sim time 0, a second before the commands
    ld = loop_delay_ms(cmd, st, t0_ns=t0)
    assert ld is not None
    assert [ms for _, ms in ld["schedule"]] == lags
    assert [t for t, _ in ld["schedule"]] == pytest.approx([1.0, 3.0, 5.0, 7.0, 9.0])
    assert ld["median"] == 20.0 and ld["max"] == 35.0
    np.testing.assert_allclose(np.array(delay_schedule_s(ld)),
                               [(1.0 + 2.0 * i, 1e-3 * lag) for i, lag in enumerate(lags)])
    assert delay_schedule_s(None) == ()


def test_a_one_piece_schedule_is_the_fixed_dead_time(tmp_path: Path) -> None:
    kw = dict(duration=1.0, figures=False, mcap=False, cases=("case1",))
    fixed = experiment_square(tmp_path / "a", command_delay=0.02, **kw)
    sched = experiment_square(tmp_path / "b", command_delay=0.0,
                              command_delay_schedule=((0.3, 0.02),), **kw)
    assert sched["results"] == fixed["results"]
    other = experiment_square(tmp_path / "c", command_delay_schedule=((0.0, 0.02), (0.5, 0.06)),
                              **kw)
    assert other["results"] != fixed["results"]
    with pytest.raises(ConfigError):
        scn.test1("case1", 1.0).__class__(command_delay_schedule=((0.5, 0.01), (0.2, 0.01)))
