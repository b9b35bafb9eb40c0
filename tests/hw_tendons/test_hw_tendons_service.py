"""The tendons service against the motor emulator, each in its own process, over a real
socketcand hub (loopback TCP) and a real Zenoh router: unit conversion m <-> rev both ways,
taut tendons, a stale command, a motor error and the strain map d * kappa."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from schemas import arm_pb2, runtime_pb2, safety_pb2
from services.tendons.odrive_can import EMULATOR_ENDPOINTS, CanSimple
from tests.support.bus import Bus
from tests.support.tendon_rig import (
    PRETENSION,
    SPOOL_R,
    STIFFNESS,
    MotorEmulator,
    service_sets,
)

TENSION_MIN = 1.0
PULL_TOL = 5e-4  # m
TENSION_TOL = 0.5  # N
REV_TOL = PULL_TOL / (2 * math.pi * SPOOL_R)  # the same 0.5 mm, in motor turns
TIMEOUT_S = 30.0  # generous: only a failing run waits it out
FAULT_STALE = 1 << 16
FAULT_SAFETY = 1 << 20
TENDON_R, ARM_L = 0.02, 0.4  # seed preset: tendon offset, backbone length


@pytest.fixture
def emulator() -> Iterator[Callable[..., MotorEmulator]]:
    started: list[MotorEmulator] = []

    def start(*sets: str) -> MotorEmulator:
        started.append(MotorEmulator(*sets))
        return started[-1]

    yield start
    for e in started:
        e.close()


def _service_sets(e: MotorEmulator) -> list[str]:
    return service_sets(e, f"tension_min={TENSION_MIN}", "rate_hz=200")


class Streamer:
    """Publishes one arm/cmd at 50 Hz on its own thread until stopped."""

    def __init__(self, bus: Bus, mode: int, values: list[float]) -> None:
        self.bus, self.msg = bus, arm_pb2.ArmCommand(mode=mode, values=values)
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.msg.header.stamp_ns = time.time_ns()
            self.bus.publish("arm/cmd", self.msg)

    def stop(self) -> None:
        self._stop.set()
        self._t.join()


def _wait_state(bus: Bus, pred: Callable[[arm_pb2.ArmState], bool]) -> arm_pb2.ArmState:
    return bus.wait_for("arm/state", arm_pb2.ArmState, pred, timeout=TIMEOUT_S)


def _preloaded(m: arm_pb2.ArmState) -> bool:
    """Enabled, no fault, wound to the service's 3 N preload: the pull of 3 N on the emulated
    spring (the first states, from the motors' start-up positions, can show no fault while the
    torque estimates lag)."""
    preload_pull = (3.0 - PRETENSION) / STIFFNESS
    return m.fault == 0 and len(m.tendon_length) == 4 and min(m.tendon_length) >= (
        preload_pull - PULL_TOL)


def _close(a: list[float], b: list[float], tol: float) -> bool:
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def _displacement_stops_taut(bus: Bus, e: MotorEmulator) -> None:
    """A displacement command that would slack tendon 1: the tension limit stops it taut and
    the other three reach their pulls (m), sent to the motors as Set_Input_Pos in rev."""
    # a CAN sniffer on the same hub sees what the service sends, in rev
    sniffer = can.Bus(interface="socketcand", host="127.0.0.1", port=e.port,
                      channel="can0")
    cs = CanSimple()
    cmd = [0.010, -0.005, 0.0, 0.004]  # tendon 1 would go slack: -0.005 m < -PRETENSION/k
    slack_at = -PRETENSION / STIFFNESS
    expected = [0.010, None, 0.0, 0.004]

    def reached(m: arm_pb2.ArmState) -> bool:
        return len(m.tendon_length) == 4 and all(
            e is None or abs(x - e) <= PULL_TOL
            for x, e in zip(m.tendon_length, expected, strict=True)) \
            and m.tendon_tension[1] >= TENSION_MIN - TENSION_TOL

    streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_DISPLACEMENT, cmd)
    try:
        st = _wait_state(bus, reached)
        assert slack_at < st.tendon_length[1] < 0.0  # paid out, but stopped while still taut
        assert st.fault & (1 << 18)  # the tension limit overrides the command, and says so
        for pull, tension in zip(st.tendon_length, st.tendon_tension, strict=True):
            # the estimate (torque / r) against the spring of the emulated tendon
            assert tension == pytest.approx(PRETENSION + STIFFNESS * pull, abs=TENSION_TOL)
            assert tension >= TENSION_MIN - TENSION_TOL  # every tendon taut
        seen: dict[int, float] = {}  # the last setpoint of each node, over >= 0.5 s from now
        t_min, deadline = time.monotonic() + 0.5, time.monotonic() + TIMEOUT_S
        t_fresh = time.time()  # the hub stamps frames: skip the sniffer's backlog from before
        while (time.monotonic() < t_min or len(seen) < 4) and time.monotonic() < deadline:
            f = sniffer.recv(0.1)
            if f is not None and f.timestamp >= t_fresh:
                node, name, sig = cs.decode(f.arbitration_id, bytes(f.data))
                if name == "Set_Input_Pos":
                    seen[node] = float(sig["Input_Pos"])
        for node in (0, 2, 3):  # rev = pull / (2 pi r)
            assert isinstance(expected[node], float)
            assert seen[node] == pytest.approx(cmd[node] / (2 * math.pi * SPOOL_R),
                                               abs=REV_TOL)
    finally:
        streamer.stop()
        sniffer.shutdown()


def _stale_command_holds(bus: Bus) -> None:
    """After the command stops: the stale fault and health say so, and the tendons hold."""
    held = _wait_state(bus, lambda m: bool(m.fault & FAULT_STALE))
    health = bus.wait_for("health/tendons", runtime_pb2.Health,
                          lambda h: any(f.name == "stale_command" and f.active
                                        for f in h.faults), timeout=TIMEOUT_S)
    assert health.state == "degraded"
    time.sleep(0.5)
    later = _wait_state(bus, lambda m: True)
    for i in (0, 2, 3):  # held where they were (tendon 1 sits on the tension limit: it may
        # creep by the friction band while the limit keeps it taut)
        assert later.tendon_length[i] == pytest.approx(held.tendon_length[i], abs=PULL_TOL)
    assert later.tendon_tension[1] >= TENSION_MIN - TENSION_TOL


def _strain_rates_bend(bus: Bus) -> None:
    """Strain rates from an even 3 N preload: bend_z grows at 0.5 1/m/s; the +y tendon (T1)
    pulls, the -y one (T3) pays out and stays taut; the torsion and extension rates are
    dropped (tendons move the bending strains only) and counted, and the preload is kept."""
    even = [(3.0 - PRETENSION) / STIFFNESS] * 4
    streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_DISPLACEMENT, even)
    try:
        kappa0 = _wait_state(bus, lambda m: _close(list(m.tendon_length), even, PULL_TOL)).q[2]
    finally:
        streamer.stop()
    streamer = Streamer(bus, arm_pb2.ArmCommand.STRAIN_RATE, [0.4, 0.0, 0.5, -0.01])
    try:
        _wait_state(bus, lambda m: len(m.q) == 4 and m.q[2] > kappa0 + 0.15)
    finally:
        streamer.stop()
    st = _wait_state(bus, lambda m: True)
    kappa = st.q[2]
    assert st.q[0] == 0.0 and st.q[3] == 0.0  # torsion and extension: not moved, not estimated
    # small-strain tendon map, independent of the model's |nu + kappa x d|: per tendon at
    # d = TENDON_R (0, cos a, sin a), pull = L (d kappa_z cos a - d kappa_y sin a) + preload
    pull_1, pull_3 = st.tendon_length[0], st.tendon_length[2]
    assert (pull_1 - pull_3) / 2 == pytest.approx(TENDON_R * kappa * ARM_L, rel=0.05)
    assert (pull_1 + pull_3) / 2 == pytest.approx(even[0], abs=2e-4)
    bus.wait_for("health/tendons", runtime_pb2.Health,
                 lambda h: h.counters["unactuated_strain_rates"] > 0, timeout=TIMEOUT_S)
    assert st.tendon_tension[2] >= TENSION_MIN - TENSION_TOL  # the paid-out tendon stays taut


def _tensions_settle(bus: Bus) -> None:
    """Tensions (N): torque control, tau = T r; the emulated spring settles at (T - T0) / k."""
    streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_TENSION, [5.0, 4.0, 5.0, 6.0])
    try:
        want = [(t - PRETENSION) / STIFFNESS for t in (5.0, 4.0, 5.0, 6.0)]
        st = _wait_state(bus, lambda m: _close(list(m.tendon_length), want, 2 * PULL_TOL))
        assert _close(list(st.tendon_tension), [5.0, 4.0, 5.0, 6.0], TENSION_TOL)
    finally:
        streamer.stop()


def test_displacement_round_trip_taut_and_stale(emulator: Callable[..., MotorEmulator],
                                                run_service: Callable[..., object],
                                                bus: Bus, safety_ok: object) -> None:
    e = emulator()
    run_service("tendons", *_service_sets(e))
    _wait_state(bus, _preloaded)  # enabled, closed loop, taut at rest
    _displacement_stops_taut(bus, e)
    # the command stops: the service reports it and holds the tendons where they are
    _stale_command_holds(bus)
    _strain_rates_bend(bus)
    _tensions_settle(bus)


def test_safety_hold_overrides_the_command(emulator: Callable[..., MotorEmulator],
                                          run_service: Callable[..., object], bus: Bus,
                                          safety_ok: Any) -> None:
    """At safety level HOLD the tendons stop following arm/cmd and hold, taut; at OK again
    they follow it; when the supervisor falls silent they hold again (fail closed)."""
    e = emulator()
    run_service("tendons", *_service_sets(e))
    _wait_state(bus, _preloaded)
    hold = safety_pb2.SafetyState(level=safety_pb2.SafetyState.HOLD, latched=True,
                                  reasons=["test: operator e-stop"])
    ok = safety_pb2.SafetyState(level=safety_pb2.SafetyState.OK)
    pull = [0.010, 0.010, 0.010, 0.010]
    safety_ok.set_state(hold)  # the supervisor publishes its state periodically
    held = _wait_state(bus, lambda m: bool(m.fault & FAULT_SAFETY))
    h = bus.wait_for("health/tendons", runtime_pb2.Health,
                     lambda h: any(f.name == "safety_hold" and f.active for f in h.faults),
                     timeout=TIMEOUT_S)
    assert "e-stop" in next(f.detail for f in h.faults if f.name == "safety_hold")
    streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_DISPLACEMENT, pull)  # while held
    try:
        time.sleep(0.5)
        later = _wait_state(bus, lambda m: True)
        for i in range(4):  # held near where they were (taut keeping may nudge them by the
            # friction band), nowhere near the commanded 10 mm, and taut
            assert abs(later.tendon_length[i] - held.tendon_length[i]) < 0.3 * pull[i]
            assert later.tendon_length[i] < 0.5 * pull[i]
            assert later.tendon_tension[i] >= TENSION_MIN - TENSION_TOL
        safety_ok.set_state(ok)  # OK again: the command is followed
        _wait_state(bus, lambda m: not m.fault & FAULT_SAFETY
                    and _close(list(m.tendon_length), pull, PULL_TOL))
        # the supervisor falls silent: held where they are, by the deadline, and said why
        safety_ok.pause()
        held = _wait_state(bus, lambda m: bool(m.fault & FAULT_SAFETY))
        h = bus.wait_for("health/tendons", runtime_pb2.Health,
                         lambda h: any(f.name == "safety_stale" and f.active for f in h.faults),
                         timeout=TIMEOUT_S)
        assert "stale" in next(f.detail for f in h.faults if f.name == "safety_stale")
        streamer.stop()  # a new target, while nobody vouches for the safety of moving
        streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_DISPLACEMENT, [0.0, 0.0, 0.0, 0.0])
        time.sleep(0.5)
        later = _wait_state(bus, lambda m: True)
        assert bool(later.fault & FAULT_SAFETY)
        for i in range(4):
            assert abs(later.tendon_length[i] - held.tendon_length[i]) < 0.3 * pull[i]
    finally:
        streamer.stop()


def test_no_supervisor_no_motion(emulator: Callable[..., MotorEmulator],
                                 run_service: Callable[..., object], bus: Bus) -> None:
    """Fail closed: without any safety/state the tendons hold (pretensioned, taut) and never
    follow arm/cmd; health says why."""
    e = emulator()
    run_service("tendons", *_service_sets(e))
    _wait_state(bus, lambda m: bool(m.fault & FAULT_SAFETY) and not m.fault & 0xFFFF)
    time.sleep(1.0)  # wound to the preload, then held
    first = _wait_state(bus, lambda m: True)
    h = bus.wait_for("health/tendons", runtime_pb2.Health,
                     lambda h: any(f.name == "safety_stale" and f.active for f in h.faults),
                     timeout=TIMEOUT_S)
    assert "no safety/state" in next(f.detail for f in h.faults if f.name == "safety_stale")
    pull = [0.010, 0.010, 0.010, 0.010]
    streamer = Streamer(bus, arm_pb2.ArmCommand.TENDON_DISPLACEMENT, pull)
    try:
        time.sleep(1.0)
        later = _wait_state(bus, lambda m: True)
    finally:
        streamer.stop()
    assert later.fault & FAULT_SAFETY
    for i in range(4):  # nowhere near the commanded 10 mm
        assert later.tendon_length[i] < 0.5 * pull[i]
        assert abs(later.tendon_length[i] - first.tendon_length[i]) < 0.3 * pull[i]


def test_motor_error_and_lost_heartbeat_reach_health(emulator: Callable[..., MotorEmulator],
                                    run_service: Callable[..., object], bus: Bus) -> None:
    e = emulator("motors.faults=[{node: 2, kind: motor_error, after_closed_loop_s: 1.0},"
                 " {node: 1, kind: lost_heartbeat, after_closed_loop_s: 1.0}]")
    run_service("tendons", *_service_sets(e))
    st = _wait_state(bus, lambda m: bool(m.fault & (1 << 2)) and bool(m.fault & (1 << 9)))
    assert not st.fault & 0b1011  # a motor error on motor 2 only
    assert st.fault & 0xF00 == 1 << 9  # the heartbeat of motor 1 (node 1) only
    health = bus.wait_for("health/tendons", runtime_pb2.Health,
                          lambda h: {"motor_error.2", "heartbeat_lost.1"} <= {
                              f.name for f in h.faults if f.active}, timeout=TIMEOUT_S)
    fault = next(f for f in health.faults if f.name == "motor_error.2")
    assert "DRV_FAULT" in fault.detail and health.state == "degraded"


def test_settings_refuse_a_schedule_the_bus_cannot_carry() -> None:
    from services.runtime.settings import load_settings
    from services.tendons.service import TendonsSettings
    from tdacm.errors import ConfigError

    ep = f"endpoints_json={EMULATOR_ENDPOINTS}"
    ok = load_settings(TendonsSettings, overrides=["rate_hz=500", ep])  # 45 % at 1 Mbit/s
    assert ok.rate_hz == 500
    with pytest.raises(ConfigError, match="bus load 82%"):
        load_settings(TendonsSettings, overrides=[
            "rate_hz=500", "feedback_rates_hz={encoder: 500, torques: 500, heartbeat: 10}", ep])
    with pytest.raises(ConfigError, match="rate_hz"):  # > 500 Hz per motor
        load_settings(TendonsSettings, overrides=["rate_hz=1000", ep])


def test_settings_require_the_watchdog_endpoints(tmp_path: Path) -> None:
    """The watchdog is on by default, so the drives' endpoint ids are required; a table that
    lacks one, or a timeout shorter than 10 set-point periods, is refused."""
    from services.runtime.settings import load_settings
    from services.tendons.service import TendonsSettings
    from tdacm.errors import ConfigError

    with pytest.raises(ConfigError, match="endpoints_json"):
        load_settings(TendonsSettings)
    assert load_settings(TendonsSettings, overrides=["watchdog_timeout_s=0"]).endpoints_json \
        is None  # the explicit opt-out
    bad = tmp_path / "flat_endpoints.json"
    bad.write_text(json.dumps({"endpoints": {
        "axis0.config.watchdog_timeout": {"id": 7, "type": "float"}}}))
    with pytest.raises(ConfigError, match="enable_watchdog"):
        load_settings(TendonsSettings, overrides=[f"endpoints_json={bad}"])
    with pytest.raises(ConfigError, match="10 set-point periods"):
        load_settings(TendonsSettings, overrides=[f"endpoints_json={EMULATOR_ENDPOINTS}",
                                                  "rate_hz=100", "watchdog_timeout_s=0.05"])
