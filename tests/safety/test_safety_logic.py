"""tdacm.safety: staleness, value checks, latching, the ordered safe state and the operator reset.

Driven with synthetic stamps and supervisor times (ms steps); expected detection instants are
computed here from the thresholds, independently of the supervisor's bookkeeping.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdacm import safety as sf
from tdacm.errors import ConfigError
from tdacm.safety import LINES, VEHICLE, WRENCH, Level, SafetyParams, SafetySupervisor

MS = 1_000_000
T0 = 1_700_000_000 * 10**9  # data time: any epoch
P_UAV = (0.0, -0.6, 1.0)


class Stack:
    """Streams at their nominal rates: wrench 1 kHz, vehicle 100 Hz, lines 30 Hz (in ms steps)."""

    def __init__(self, sup: SafetySupervisor) -> None:
        self.sup = sup
        self.t_ms = 0
        self.f = np.zeros(6)
        self.on = {LINES: True, WRENCH: True, VEHICLE: True}
        self.decisions: list[tuple[int, Level, bool]] = []

    def step(self, n: int = 1, mono_extra_ms: int = 0) -> None:
        for _ in range(n):
            self.t_ms += 1
            stamp, mono = T0 + self.t_ms * MS, (self.t_ms + mono_extra_ms) * MS
            if self.on[WRENCH]:
                self.sup.on_wrench(stamp, mono, self.f)
            if self.on[VEHICLE] and self.t_ms % 10 == 0:
                self.sup.on_vehicle(stamp, mono, P_UAV, (0.0, 0.0, 0.0), True)
            if self.on[LINES] and self.t_ms % 33 == 0:
                self.sup.on_lines(stamp, mono, [0.1, 0.2, 1.2, -0.1])
            d = self.sup.evaluate(stamp, mono)
            self.decisions.append((self.t_ms, d.level, d.latched))


def running(**kw: object) -> Stack:
    sup = SafetySupervisor(SafetyParams(required_services=("controller",), **kw))  # type: ignore[arg-type]
    sup.on_liveliness("controller", True)
    s = Stack(sup)
    s.step(100)
    assert sup.level == Level.OK and not sup.latched
    return s


def first_trip(s: Stack) -> int:
    return next(t for t, lvl, latched in s.decisions if latched)


def test_startup_waits_unlatched_then_arms_by_itself() -> None:
    sup = SafetySupervisor(SafetyParams(required_services=("controller",)))
    s = Stack(sup)
    s.step(50)
    d = sup.evaluate(T0 + 50 * MS, 50 * MS)
    assert d.level == Level.HOLD and not d.latched
    assert "waiting for service controller" in d.reasons
    sup.on_liveliness("controller", True)
    s.step(1)
    assert sup.level == Level.OK and not sup.latched


def test_no_auto_arm_needs_the_operator() -> None:
    sup = SafetySupervisor(SafetyParams(auto_arm=False))
    s = Stack(sup)
    s.step(100)
    assert sup.level == Level.HOLD and not sup.latched
    ok, why = sup.reset(T0 + 100 * MS, 100 * MS)
    assert ok, why
    s.step(1)
    assert sup.level == Level.OK


def test_settle_holds_the_automatic_ok_until_everything_was_steady_that_long() -> None:
    sup = SafetySupervisor(SafetyParams(arm_settle_s=0.5))
    s = Stack(sup)
    # all three inputs are there from the first line sample (33 ms); a wrench gap at 200-260 ms
    # (stale past 20 ms, while lines and vehicle go on) restarts the wait, never trips
    s.step(200)
    s.on[WRENCH] = False
    s.step(60)
    s.on[WRENCH] = True
    s.step(1000)
    assert not any(latched for _, _, latched in s.decisions)
    ok_at = next(t for t, lvl, _ in s.decisions if lvl == Level.OK)
    # steady again at the first wrench after the gap (261 ms: its stamp is the newest again)
    assert ok_at == 261 + 500
    assert all(lvl == Level.HOLD for t, lvl, _ in s.decisions if t < ok_at)
    d = sup.evaluate(T0 + s.t_ms * MS, s.t_ms * MS)
    assert d.level == Level.OK and not d.latched


def test_settling_is_reported_and_a_fault_during_it_still_trips() -> None:
    sup = SafetySupervisor(SafetyParams(arm_settle_s=1.0))
    s = Stack(sup)
    s.step(300)
    d = sup.evaluate(T0 + s.t_ms * MS, s.t_ms * MS)
    assert d.level == Level.HOLD and not d.latched
    assert any(r.startswith("settling: everything steady for") for r in d.reasons), d.reasons
    s.f = np.array([0.0, 0.0, 0.0, math.nan, 0.0, 0.0])  # a bad value is no start transient
    s.step(1)
    assert sup.latched and sup.level == Level.HOLD


def test_settle_must_be_finite_and_not_negative() -> None:
    for bad in (-0.1, math.inf, math.nan):
        with pytest.raises(ConfigError, match="arm_settle_s"):
            SafetyParams(arm_settle_s=bad)


@pytest.mark.parametrize(("topic", "limit_ms"), [(WRENCH, 20), (VEHICLE, 100), (LINES, 200)])
def test_stale_input_trips_right_after_its_threshold(topic: str, limit_ms: int) -> None:
    s = running()
    s.on[topic] = False
    period = {WRENCH: 1, VEHICLE: 10, LINES: 33}[topic]
    last = s.t_ms - s.t_ms % period  # stamp (ms) of the last sample that came
    s.step(limit_ms + 50)
    # stale at the first sample of another input whose stamp is more than `limit` after `last`
    # (data time advances with the other streams' stamps)
    others = [p for t, p in ((WRENCH, 1), (VEHICLE, 10), (LINES, 33)) if t != topic]
    expected = min(k for k in range(last + 1, last + 400)
                   if k - last > limit_ms and any(k % p == 0 for p in others))
    assert first_trip(s) == expected
    d = s.sup.evaluate(T0 + s.t_ms * MS, s.t_ms * MS)
    assert d.level == Level.HOLD and d.latched
    assert any(r.startswith(f"stale {topic}") for r in d.reasons)


def test_whole_stack_stall_is_not_a_stale_sensor_until_silence() -> None:
    s = running()
    t, mono = s.t_ms, s.t_ms * MS
    # nothing arrives for 50 ms of supervisor time (a descheduled machine): data time stands still
    d = s.sup.evaluate(T0 + t * MS, mono + 50 * MS)
    assert d.level == Level.OK
    s.step(5, mono_extra_ms=50)  # the streams resume, late but consistent
    assert s.sup.level == Level.OK
    # silent for longer than silence_factor * 20 ms: the wrench is stale in supervisor time
    d = s.sup.evaluate(T0 + s.t_ms * MS, (s.t_ms + 50 + 61) * MS)
    assert d.latched and any(r.startswith("silent force/wrench") for r in d.reasons)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_wrench_trips_at_once(bad: float) -> None:
    s = running()
    F = np.zeros(6)
    F[5] = bad
    s.sup.on_wrench(T0 + (s.t_ms + 1) * MS, (s.t_ms + 1) * MS, F)
    d = s.sup.evaluate(T0 + (s.t_ms + 1) * MS, (s.t_ms + 1) * MS)
    assert d.latched and d.level == Level.HOLD
    assert any(r.startswith("invalid force/wrench") for r in d.reasons)


def test_out_of_range_values_trip() -> None:
    for feed in (lambda sup, t: sup.on_wrench(t, t - T0, [0, 0, 0, 0, 0, 600.0]),
                 lambda sup, t: sup.on_lines(t, t - T0, [0.1, 50.0]),
                 lambda sup, t: sup.on_vehicle(t, t - T0, P_UAV, (30.0, 0, 0), True),
                 lambda sup, t: sup.on_vehicle(t, t - T0, (0.0, -0.6, 40.0), (0, 0, 0), True)):
        s = running()
        t = T0 + (s.t_ms + 1) * MS
        feed(s.sup, t)
        assert s.sup.evaluate(t, t - T0).latched


def test_force_limit_in_contact_retreats_along_the_wall_normal_then_holds() -> None:
    s = running()
    s.f = np.array([0, 0, 0, 0, 5.0, 0])  # in contact (|f| 5 N > 0.5 N), under the limit
    s.step(10)
    assert s.sup.level == Level.OK
    s.f = np.array([0, 0, 0, 0, 16.0, 0])  # over 15 N
    s.step(1)
    d = s.sup.evaluate(T0 + s.t_ms * MS, s.t_ms * MS)
    assert d.level == Level.RETREAT and d.latched
    np.testing.assert_allclose(d.retreat_direction, (0.0, -1.0, 0.0))
    s.f = np.array([0, 0, 0, 0, 3.0, 0])  # still touching: keep retreating
    s.step(20)
    assert s.sup.level == Level.RETREAT
    s.f = np.zeros(6)  # off the wall
    s.step(2)
    assert s.sup.level == Level.HOLD and s.sup.latched
    s.step(2000)
    assert s.sup.level == Level.HOLD  # never OK by itself


def test_contact_axis_measures_the_push_not_the_load() -> None:
    s = running(contact_axis_ft=(-1.0, 0.0, 0.0))
    s.f = np.array([0, 0, 0, 3.0, 0, 30.0])  # 30 N sideways (weight), pulling off the wall
    s.step(10)
    assert s.sup.level == Level.OK and s.sup.force_N == pytest.approx(-3.0)
    s.f = np.array([0, 0, 0, -16.0, 0, 0.0])  # pushing 16 N along the axis
    s.step(1)
    assert s.sup.level == Level.RETREAT


def test_force_over_the_limit_at_start_waits_then_trips_once_armed() -> None:
    sup = SafetySupervisor(SafetyParams())
    s = Stack(sup)
    s.f = np.array([0, 0, 0, 0, 0, 30.0])  # a start transient
    s.step(50)
    assert sup.level == Level.HOLD and not sup.latched
    s.f = np.zeros(6)
    s.step(50)
    assert sup.level == Level.OK and not sup.latched


def test_trip_in_contact_retreats_and_a_long_retreat_ends_in_hold() -> None:
    s = running(retreat_max_s=0.3)
    s.f = np.array([0, 0, 0, 0, 4.0, 0])
    s.step(5)
    s.sup.on_estop(True, "test", "pendant")
    s.step(1)
    assert s.sup.level == Level.RETREAT
    s.step(299)
    assert s.sup.level == Level.RETREAT
    s.step(2)
    assert s.sup.level == Level.HOLD


def test_reset_only_by_the_operator_and_only_when_clear() -> None:
    s = running()
    s.sup.on_estop(True, "test", "pendant")
    s.step(5)
    assert s.sup.latched and any("e-stop by pendant" in r for r in s.sup.evaluate(0, 0).reasons)
    s.sup.on_estop(False)
    s.step(100)
    assert s.sup.latched and s.sup.level == Level.HOLD  # releasing the e-stop is no reset
    s.sup.on_estop(True)
    ok, why = s.sup.reset(T0 + s.t_ms * MS, s.t_ms * MS)
    assert not ok and "e-stop" in why
    s.sup.on_estop(False)
    ok, why = s.sup.reset(T0 + s.t_ms * MS, s.t_ms * MS)
    assert ok, why
    s.step(10)
    assert s.sup.level == Level.OK and not s.sup.latched


def test_reset_refused_while_an_input_is_stale() -> None:
    s = running()
    s.on[LINES] = False
    s.step(300)
    ok, why = s.sup.reset(T0 + s.t_ms * MS, s.t_ms * MS)
    assert not ok and "stale vision/lines" in why
    s.on[LINES] = True
    s.step(40)
    ok, why = s.sup.reset(T0 + s.t_ms * MS, s.t_ms * MS)
    assert ok, why


def test_companion_link_lost_is_failsafe_and_stays() -> None:
    s = running()
    t = T0 + (s.t_ms + 1) * MS
    s.sup.on_vehicle(t, t - T0, P_UAV, (0, 0, 0), False)
    d = s.sup.evaluate(t, t - T0)
    assert d.level == Level.FAILSAFE and d.latched
    s.step(200)
    assert s.sup.level == Level.FAILSAFE


def test_vehicle_silence_is_link_loss() -> None:
    s = running()
    s.on[VEHICLE] = False
    s.step(1100)
    assert s.sup.level == Level.FAILSAFE
    assert any("companion link lost" in r for r in s.sup.evaluate(0, s.t_ms * MS).reasons)


def test_clock_jumps_trip() -> None:
    s = running()
    t = T0 + (s.t_ms + 1) * MS
    s.sup.on_wrench(t + 10 * 10**9, t - T0, np.zeros(6))  # this sensor's clock stepped +10 s
    d = s.sup.evaluate(t, t - T0)
    assert d.latched and any("clock jump: force/wrench" in r and "ahead" in r for r in d.reasons)
    s = running()
    t = T0 + (s.t_ms + 1) * MS
    s.sup.on_wrench(t - 5 * 10**9, t - T0, np.zeros(6))  # ... or went back 5 s
    d = s.sup.evaluate(t, t - T0)
    assert d.latched and any("went back" in r for r in d.reasons)


def test_clock_domains_keep_a_drifting_sim_clock_apart() -> None:
    # the vehicle state is stamped by a sim that fell 2 s behind the wall-stamped devices
    sup = SafetySupervisor(SafetyParams(clock_domains={VEHICLE: "sim"}))
    for k in range(1, 300):
        mono, wall = k * MS, T0 + k * MS
        sup.on_wrench(wall, mono, np.zeros(6))
        if k % 10 == 0:
            sup.on_vehicle(wall - 2 * 10**9, mono, P_UAV, (0, 0, 0), True)
        if k % 33 == 0:
            sup.on_lines(wall, mono, [0.1, 0.2])
        d = sup.evaluate(wall, mono)
    assert d.level == Level.OK and not d.latched, d.reasons
    # alone in its domain, the vehicle state is still judged by silence
    for k in range(300, 700):
        sup.on_wrench(T0 + k * MS, k * MS, np.zeros(6))
        d = sup.evaluate(T0 + k * MS, k * MS)
    assert d.latched and any("silent vehicle/state" in r for r in d.reasons)
    # without domains the same stream is a clock jump and stale
    sup = SafetySupervisor(SafetyParams())
    sup.on_wrench(T0, 0, np.zeros(6))
    sup.on_lines(T0, 0, [0.1, 0.2])
    sup.on_vehicle(T0 - 2 * 10**9, 0, P_UAV, (0, 0, 0), True)
    sup.on_vehicle(T0 - 2 * 10**9 + MS, MS, P_UAV, (0, 0, 0), True)
    assert any("stale vehicle/state" in r for r in sup.evaluate(T0, MS).reasons)


def test_service_loss_trips_and_health_faults_trip() -> None:
    s = running()
    s.sup.on_liveliness("controller", False)
    s.step(1)
    assert s.sup.latched and any("service controller lost" in r
                                 for r in s.sup.evaluate(0, s.t_ms * MS).reasons)
    s = running()
    s.sup.on_health("force", [("frozen_stream", True, "ft_sequence stuck at 7"),
                              ("unrelated", True, "")])
    s.step(1)
    reasons = s.sup.evaluate(0, s.t_ms * MS).reasons
    assert s.sup.latched and any("force fault frozen_stream" in r for r in reasons)
    assert not any("unrelated" in r for r in reasons)


def _reset(s: Stack, *gone: str) -> tuple[bool, str]:
    return s.sup.reset(T0 + s.t_ms * MS, s.t_ms * MS, gone)


def test_a_restarted_service_clears_the_faults_its_previous_run_left() -> None:
    s = running()
    s.sup.on_liveliness("force", True)
    s.sup.on_health("force", [("frozen_stream", True, "ft_sequence stuck at 7")])
    s.step(1)
    assert s.sup.latched
    s.sup.on_liveliness("force", False)               # it dies with the fault ...
    s.step(1)
    assert not _reset(s)[0]                           # ... which holds while it is gone
    s.sup.on_liveliness("force", True)                # restarted: its health lists no fault
    s.sup.on_health("force", [("stream_lost", False, "")])
    s.step(1)
    ok, why = _reset(s)
    assert ok, why


def test_a_gone_service_holds_until_the_operator_acknowledges_its_removal() -> None:
    """A non-required service that vanished with a trip fault: the reset is refused (naming the
    way out) until the operator acknowledges it by name; a live or a required service, or a name
    never seen, cannot be acknowledged, and a refused acknowledgement forgets nothing."""
    s = running()
    for name in ("recorder", "vision"):
        s.sup.on_liveliness(name, True)
    s.sup.on_health("recorder", [("handler_errors_repeated", True, "10 in 1.0 s")])
    s.step(1)
    s.sup.on_liveliness("recorder", False)            # stopped for good (tdacm up, config)
    s.step(5)
    ok, why = _reset(s)
    assert not ok and "recorder fault handler_errors_repeated" in why, why
    assert "service recorder gone" in why and "--ack-gone recorder" in why, why
    for bad, what in (("controller", "required"), ("vision", "alive"), ("nobody", "never seen")):
        ok, why = _reset(s, "recorder", bad)
        assert not ok and what in why, why            # refused as a whole ...
        ok, why = _reset(s)
        assert not ok and "recorder fault" in why, why  # ... and the fault is still there
    ok, why = _reset(s, "recorder")
    assert ok and "acknowledged gone: recorder" in why, why
    s.step(5)
    assert s.sup.level == Level.OK and not s.sup.latched


def test_a_required_service_that_is_gone_keeps_holding() -> None:
    s = running()
    s.sup.on_health("controller", [("diverged", True, "")])
    s.sup.on_liveliness("controller", False)
    s.step(5)
    ok, why = _reset(s, "controller")
    assert not ok and "required" in why, why
    ok, why = _reset(s)
    assert not ok and "service controller lost" in why, why


def test_retreat_direction_from_the_reference_plane_points_to_the_uav() -> None:
    s = running()
    s.sup.on_plane([0.0, 2.0, 0.0, 0.0])  # y = 0 plane, normal given the wrong way round
    np.testing.assert_allclose(s.sup.retreat_direction(), (0.0, -1.0, 0.0))
    s.sup.on_plane([0.0, 0.0, 0.0, 1.0])  # degenerate: ignored
    np.testing.assert_allclose(s.sup.retreat_direction(), (0.0, -1.0, 0.0))


def test_bad_params_are_config_errors() -> None:
    with pytest.raises(ConfigError):
        SafetyParams(timeouts_s={WRENCH: 0.0})
    with pytest.raises(ConfigError):
        SafetyParams(contact_threshold_N=20.0)
    with pytest.raises(ConfigError):
        SafetyParams(geofence_min=(0, 0, 0), geofence_max=(1, -1, 1))


# ---------------------------------------------------------------------- fail closed (issue 17)
MS_NS = MS


def test_gate_holds_without_a_safety_state_and_when_it_is_stale() -> None:
    g = sf.safety_gate(None, None, 5 * MS_NS)
    assert (g.level, g.fresh) == (sf.Level.HOLD, False) and "no safety/state" in g.reason
    # fresh: the supervisor's word, whatever it is
    for level in sf.Level:
        g = sf.safety_gate(int(level), 0, 300 * MS_NS)  # exactly at the deadline: still fresh
        assert (g.level, g.fresh, g.reason) == (level, True, "")
    g = sf.safety_gate(int(sf.Level.OK), 0, 301 * MS_NS)  # older than 3 periods: HOLD
    assert (g.level, g.fresh) == (sf.Level.HOLD, False) and "301 ms > 300 ms" in g.reason
    g = sf.safety_gate(int(sf.Level.OK), 0, 900 * MS_NS, deadline_s=1.0)  # a relaxed setting
    assert g.fresh and g.level == sf.Level.OK
    assert pytest.approx(3 * sf.SUPERVISOR_PERIOD_S) == sf.SAFETY_DEADLINE_S


def test_gate_holds_on_an_unknown_level_and_refuses_a_bad_deadline() -> None:
    g = sf.safety_gate(7, 0, 0)
    assert g.level == sf.Level.HOLD and "unknown safety level 7" in g.reason
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError):
            sf.safety_gate(0, 0, 0, deadline_s=bad)


def test_a_restarted_supervisor_is_latched_until_the_operator_resets() -> None:
    sup = sf.SafetySupervisor(sf.SafetyParams(timeouts_s={sf.WRENCH: 0.02}))
    sup.latch_restart(now_ns=10, restarts=1)
    t = 0
    for k in range(50):  # every input there, nothing wrong, auto_arm on: no OK by itself
        t = k * MS_NS
        sup.on_wrench(t, t, np.zeros(6))
        d = sup.evaluate(t, t)
        assert d.level == sf.Level.HOLD and d.latched, d
    assert any(r.startswith(sf.RESTARTED) for r in d.reasons), d
    ok, why = sup.reset(t, t)
    assert ok, why
    assert sup.evaluate(t, t).level == sf.Level.OK
