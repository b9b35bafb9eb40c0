"""Loop-delay compensation (tdacm.control.delay): the in-flight penetration against a direct
integral of the held commands, the prediction against a dead-time plant, and the closed loop
against the same loop without the dead time."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm.control.delay import DelayCompensated, advance, in_flight, predicted_force
from tdacm.control.gains import packaged_gains_path, parse_gains_yaml
from tdacm.control.laws import ClosingHistory
from tdacm.errors import ConfigError
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import run

TUNED = parse_gains_yaml(packaged_gains_path("proposed", "ideal").read_text()).model()


def _held_integral(ts: np.ndarray, vs: np.ndarray, a: float, b: float) -> float:
    """int_a^b of the command v_k held on [ts[k], ts[k+1]) (0 before ts[0]), summed by piece."""
    edges = np.append(ts, np.inf)
    total = 0.0
    for k in range(len(vs)):
        lo, hi = max(a, edges[k]), min(b, edges[k + 1])
        if hi > lo:
            total += vs[k] * (hi - lo)
    return total


@pytest.mark.parametrize("tau", [0.0015, 0.02, 0.1])
def test_in_flight_is_the_integral_of_the_held_commands(tau: float) -> None:
    rng = np.random.default_rng(3)
    h, ts, vs = ClosingHistory(), [], []
    for _ in range(300):
        dt = float(rng.uniform(2e-4, 8e-3))  # uneven steps, as wrench stamps are
        h = advance(h, dt, tau)
        ref = _held_integral(np.array(ts), np.array(vs), h.t - tau, h.t) if ts else 0.0
        assert in_flight(h, tau) == pytest.approx(ref, abs=1e-15)
        v = float(rng.normal(0.0, 5e-3))
        ts.append(h.t)
        vs.append(v)
        h = replace(h, v=v)
    # what is kept is what the window needs: one step at or before t - tau, the rest after
    assert h.past[0][0] <= h.t - tau and all(t > h.t - tau for t, _ in h.past[1:])


def test_prediction_is_the_force_once_the_commands_in_flight_have_acted() -> None:
    """Dead-time plant x_dot(t) = v(t - tau), f = k_e x: with k_e_hat = k_e the predicted force
    at each step is the force after every command issued so far has reached the plant."""
    k_e, dt, n_delay = 1e4, 1e-3, 25
    tau = n_delay * dt
    rng = np.random.default_rng(7)
    cmds = rng.normal(0.0, 2e-3, 400)
    x = 1e-4  # m, in contact
    applied = [0.0] * n_delay + list(cmds)  # what reaches the plant in step k
    h = ClosingHistory()
    for k in range(300):
        h = advance(h, dt, tau) if k else h
        f_pred = predicted_force(k_e, h, k_e * x, tau, 0.0)
        x_after = x + dt * sum(applied[k:k + n_delay])  # the commands in flight, acted
        assert f_pred == pytest.approx(k_e * x_after, rel=1e-9, abs=1e-9)
        h = replace(h, v=float(cmds[k]))
        x += dt * applied[k]


def test_no_prediction_out_of_contact_and_never_a_pull() -> None:
    h = advance(replace(advance(ClosingHistory(), 0.01, 0.02), v=0.01), 0.01, 0.02)
    assert in_flight(h, 0.02) == pytest.approx(1e-4)
    assert predicted_force(1e4, h, 0.05, 0.02, 0.1) == 0.05    # below the threshold: measured
    assert predicted_force(1e4, h, 0.5, 0.02, 0.1) == pytest.approx(1.5)
    away = replace(h, X=-1e-3)
    assert predicted_force(1e4, away, 0.5, 0.02, 0.1) == 0.0   # predicted lift-off


def test_zero_compensation_is_the_law_itself_and_negative_is_refused() -> None:
    assert not isinstance(scn.make_controller("proposed"), DelayCompensated)
    assert isinstance(scn.make_controller("proposed", delay_compensation_s=0.02),
                      DelayCompensated)
    with pytest.raises(ConfigError):
        scn.make_controller("proposed", delay_compensation_s=-0.01)
    with pytest.raises(ConfigError):
        DelayCompensated(scn.make_controller("pd_pi"), 0.0)


def _steady_force_rmse(delay: float, compensation: float) -> float:
    """N: force RMSE of the tuned proposed law on the ideal plant, 2.5 N then 0.5 N from 2 s,
    over the steady windows (0.5-2 s and 2.3-3 s: after the impact and the step, whose
    response no compensation can bring before the dead time)."""
    sc = replace(scn.test1("case1", 3.0), force_switch_time=2.0, command_delay=delay,
                 closing_speed_max=0.005)
    c = scn.make_controller("proposed", TUNED, projection=True,
                            closing_speed_max=0.005, delay_compensation_s=compensation)
    tr = run(c, sc)
    assert not tr.diverged
    k = ((tr.t > 0.5) & (tr.t < 2.0)) | ((tr.t > 2.3) & (tr.t < 3.0))
    return float(np.sqrt(np.mean((tr.f_dn[k] - tr.f_n[k]) ** 2)))


def test_compensated_loop_with_a_dead_time_holds_the_force_like_the_loop_without() -> None:
    """40 ms of dead time make the tuned force loop limit-cycle (about 1 N RMSE); compensated
    for 40 ms it holds the force within a few hundredths of a newton, as with no dead time,
    and a compensation 25 % off still takes most of the limit cycle away."""
    none = _steady_force_rmse(0.0, 0.0)
    delayed = _steady_force_rmse(0.04, 0.0)
    assert none < 0.02 and delayed > 0.5
    assert _steady_force_rmse(0.04, 0.04) < 0.05
    for off in (0.03, 0.05):
        assert _steady_force_rmse(0.04, off) < 0.25 * delayed
