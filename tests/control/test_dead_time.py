"""The twin's loop delay: a dead time that follows a schedule, and the schedule a log gives.

``DeadTime`` with a schedule delays each sample by the piece in force when it was put, in put
order (a queue); ``score.loop_delay_ms`` recovers a delay that changes between windows from
the commanded and the measured strain rates; a one-piece schedule is the fixed dead time."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from schemas import arm_pb2, controller_pb2, force_pb2
from services.experiments.run import experiment_square
from services.experiments.score import (
    delay_schedule_s,
    force_loop_delay_ms,
    law_steps_s,
    loop_delay_ms,
)
from tdacm.errors import ConfigError
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import StepTaken
from tdacm.experiments.runner import DeadTime, Scenario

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


def _sparse_loop(arrival_ms: int, seed: int = 5) -> tuple[list, list, list, list]:
    """A stack-like log: commands (2 rates) at 2-12 ms intervals on a 2 ms lattice (the law on
    the newest wrench when free), each reaching the plant ``arrival_ms`` after its stamp and
    acting from the next 1 ms step on; the force moves as c . rates (f_dot, N/s); the 500 Hz
    wrench and the 100 Hz arm/state sampled after their step."""
    rng = np.random.default_rng(seed)
    n = 6000
    stamps = np.cumsum(rng.choice([2, 2, 2, 4, 4, 6, 8, 12], 3000))
    stamps = stamps[stamps < n - 20]
    u = np.cumsum(rng.normal(0.0, 0.3, (stamps.size, 2)), axis=0)
    status, wrench, cmd, state = [], [], [], []
    for t, v in zip(stamps, u, strict=True):
        m = controller_pb2.ControllerStatus(mode="contact", trigger="wrench")
        m.header.stamp_ns = int(t) * 1_000_000
        m.q_dot_des.extend(v.tolist())
        status.append(m)
        c = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE)
        c.header.stamp_ns = m.header.stamp_ns
        c.values.extend(v.tolist())
        cmd.append(c)
    f, rate = 2.5, np.zeros(2)
    for k in range(1, n):  # the step ending at k ms moves at the newest command arrived before it
        j = np.searchsorted(stamps + arrival_ms, k - 1, side="right") - 1
        rate = u[j] if j >= 0 else np.zeros(2)
        f += 1e-3 * float(np.array([3.0, -2.0]) @ rate)
        if k % 2 == 0:
            w = force_pb2.WrenchStamped()
            w.header.stamp_ns = k * 1_000_000
            w.wrench.linear.z = f
            wrench.append(w)
        if k % 10 == 0:
            a = arm_pb2.ArmState()
            a.header.stamp_ns = k * 1_000_000
            a.q_dot.extend(rate.tolist())
            state.append(a)
    return status, wrench, cmd, state


def test_the_force_loops_lag_is_when_sparse_commands_act() -> None:
    """On sparse, irregular commands :func:`force_loop_delay_ms` reads when they act (arrival
    + the plant step); :func:`loop_delay_ms` reads their age at the arm's samples, which is
    more (the hold of each)."""
    for arrival in (3, 5, 9):
        status, wrench, cmd, state = _sparse_loop(arrival)
        fl = force_loop_delay_ms(status, wrench, 0.0)
        assert fl is not None and fl["windows"] >= 4
        assert fl["median"] == arrival + 1 and fl["max"] == arrival + 1
        arm = loop_delay_ms(cmd, state, window_s=1.0, max_ms=60, t0_ns=0)
        assert arm is not None and arm["median"] > fl["median"]
    assert len(law_steps_s(status, 0.0)) == len(status)
    assert force_loop_delay_ms(status[:5], wrench, 0.0) is None


def test_law_steps_hold_the_output_between_them() -> None:
    """``Scenario.law_steps``: every step's time is the default loop bit for bit; every 4 ms
    holds the law's output for 4 ms (dt 4 ms) and moves otherwise; the ideal plant refuses."""
    from services.experiments.run import load_gains
    from tdacm.experiments.compliant import run_model
    from tdacm.experiments.runner import LawSteps, run

    ls = LawSteps((0.004, 0.008, 0.016), 1e-3)
    assert [ls.dt_at(k) for k in (2, 3, 4, 5, 8, 12, 16)] == pytest.approx(
        [1e-3, None, 2e-3, None, 4e-3, None, 8e-3])
    assert LawSteps((), 1e-3).dt_at(7) == 1e-3
    sc = replace(scn.test1("case1", 0.3), feature_rate=30.0, feature_latency=0.033)
    gains = load_gains(None)[0]["proposed"]

    def trace(s: Scenario) -> object:
        law = scn.make_controller("proposed", gains, projection=True, k_e_hat=s.k_e_hat)
        return run_model(law, s, dynamics="kinematic")

    base = trace(sc)
    every = trace(replace(sc, law_steps=tuple(k * 1e-3 for k in range(301))))
    np.testing.assert_array_equal(every.f_n, base.f_n)
    np.testing.assert_array_equal(every.V_cmd, base.V_cmd)
    held = trace(replace(sc, law_steps=tuple(k * 4e-3 for k in range(75))))
    v = held.V_cmd[40:290]
    assert np.all(v[1:4] == v[0]) and not np.array_equal(held.f_n, base.f_n)
    with pytest.raises(ConfigError, match="law_steps"):
        law = scn.make_controller("proposed", gains, projection=True, k_e_hat=sc.k_e_hat)
        run(law, replace(sc, law_steps=(0.1,)))


@pytest.mark.parametrize("dead_ms", [7, 10])
def test_the_twins_lag_is_its_dead_time_and_the_step_the_plant_acts_in(dead_ms: int) -> None:
    """``score.loop_delay_ms`` on the twin's own loop, recorded as the sim records the stack's
    (each command at the stamp of the force it answers, arm/state at 100 Hz after the step whose
    rate it carries), reads the dead time plus one plant step: ``experiment_twin`` takes that
    step off the stack's lag (TWIN_LAG_STEP_S), so that its loop lags as much as the stack's."""
    from services.experiments.run import TWIN_LAG_STEP_S, load_gains
    from tdacm.experiments.compliant import run_model

    sc = replace(scn.test1("case1", 2.0), feature_rate=30.0, feature_latency=0.033,
                 command_delay=dead_ms * 1e-3, closing_speed_max=0.005)
    law = scn.make_controller("proposed", load_gains(None)[0]["proposed"], projection=True,
                              k_e_hat=sc.k_e_hat, closing_speed_max=sc.closing_speed_max)
    cmd, st = [], []

    def record(s: StepTaken) -> None:
        c = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE)
        c.header.stamp_ns = s.k * 1_000_000
        c.values.extend(float(v) for v in np.asarray(s.out.q_dot_des)[4:])
        cmd.append(c)
        if (s.k + 1) % 10 == 0:  # the state after this step, which moves at q_dot_cmd
            a = arm_pb2.ArmState()
            a.header.stamp_ns = (s.k + 1) * 1_000_000
            a.q_dot.extend(float(v) for v in np.asarray(s.q_dot_cmd)[4:])
            st.append(a)

    run_model(law, sc, dynamics="kinematic", on_step=record)
    ld = loop_delay_ms(cmd, st, window_s=0.5, max_ms=40, t0_ns=0)
    assert ld is not None and ld["windows"] >= 2
    assert ld["median"] == dead_ms + round(TWIN_LAG_STEP_S * 1e3)
