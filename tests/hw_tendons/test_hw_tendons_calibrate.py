"""`tdacm calibrate tendons` through the bus: the CLI as its own process against the motor
emulator (socketcand on loopback, each tendon with its own loose cable, ``motors.slack_m``) on a
real Zenoh router, safety/state from a stand-in supervisor and a straight arm on mocap/pose.
The zeros it finds are the emulator's slack offsets; the tendons service loads the
tendons.yaml it writes. Faults (a torque limit, a wind that times out, a bent arm on mocap, no
safety/state) hold the motors, exit 2 and write nothing."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from schemas import arm_pb2
from services.tendons.odrive_can import EMULATOR_ENDPOINTS
from tdacm.calibration import tendons as tc
from tests.support.bus import Bus
from tests.support.tendon_rig import SPOOL_R, STIFFNESS, MotorEmulator, Sniffer

SLACK_M = {0: 0.004, 1: -0.003, 2: 0.007, 3: 0.0}
"""m of loose cable per node: the knee of node i is at motor position SLACK_M[i] / (2 pi r)."""
ZERO_TOL_REV = 2e-4 / (2 * math.pi * SPOOL_R)  # 0.2 mm of tendon
PRETENSION = 3.0  # N, the tendons service's preload_tension
ARM_L = 0.4  # seed preset backbone length (m)
T_UAV_BASE = (0.15, 0.0, -0.05)  # seed preset arm base in uav (m)


@pytest.fixture
def emulator() -> Iterator[MotorEmulator]:
    slack = "{" + ", ".join(f"{n}: {v}" for n, v in SLACK_M.items()) + "}"
    e = MotorEmulator("motors.axis.pretension=0.0", f"motors.slack_m={slack}")
    yield e
    e.close()


def _calibrate(endpoint: str, e: MotorEmulator, out: Path, *extra: str,
               watchdog: bool = True, speed_m_s: float = 0.01) -> subprocess.CompletedProcess[str]:
    sets = [f"socketcand_port={e.port}", f"spool_radius={SPOOL_R}",
            f"preload_tension={PRETENSION}", f"endpoints_json={EMULATOR_ENDPOINTS}",
            f"watchdog_timeout_s={0.5 if watchdog else 0.0}"]
    argv = [sys.executable, "-m", "services.cli.main", "calibrate", "tendons",
            "--connect", endpoint, *[a for s in sets for a in ("--setting", s)],
            "--speed-m-s", str(speed_m_s), "--out", str(out), "--json", *extra]
    return subprocess.run(argv, capture_output=True, text=True, timeout=180)


class StraightArm:
    """mocap/pose at 20 Hz: the uav at rest and the tip of a straight arm ahead of the base
    (``tip_offset_m`` sideways: a bent arm)."""

    def __init__(self, bus: Bus, tip_offset_m: float = 0.0) -> None:
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        self.msg = FrameTransforms()
        for frame, xyz in (("uav", (0.0, 0.0, 1.0)),
                           ("tip", (T_UAV_BASE[0] + ARM_L, tip_offset_m, 1.0 + T_UAV_BASE[2]))):
            tf = self.msg.transforms.add(parent_frame_id="world", child_frame_id=frame)
            tf.translation.x, tf.translation.y, tf.translation.z = xyz
            tf.rotation.w = 1.0
        self.bus, self._stop = bus, threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self.bus.publish("mocap/pose", self.msg)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)


def test_calibrate_finds_the_slack_offsets_and_the_service_loads_them(
        emulator: MotorEmulator, zenoh_router: str, bus: Bus, safety_ok: object,
        run_service, tmp_path: Path) -> None:
    out = tmp_path / "tendons.yaml"
    arm = StraightArm(bus)
    try:
        p = _calibrate(zenoh_router, emulator, out)
    finally:
        arm.close()
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert set(r) >= {"node_ids", "zero_rev", "stiffness_N_per_m", "slack_N", "fit_rms_N",
                      "n_samples", "pretension_N", "tension_N", "pretension_pull_m",
                      "straight", "duration_s", "out"}
    want = [SLACK_M[n] / (2 * math.pi * SPOOL_R) for n in r["node_ids"]]
    assert r["zero_rev"] == pytest.approx(want, abs=ZERO_TOL_REV)
    assert r["stiffness_N_per_m"] == pytest.approx([STIFFNESS] * 4, rel=0.1)
    assert r["tension_N"] == pytest.approx([PRETENSION] * 4, abs=0.45)
    assert r["pretension_pull_m"] == pytest.approx([PRETENSION / STIFFNESS] * 4, abs=1e-3)
    assert r["straight"]["bend_deg"] < 0.1 and r["straight"]["offset_m"] < 1e-3
    cal = tc.from_yaml(out.read_text())
    assert list(cal.zero_rev) == r["zero_rev"]
    # the tendons service on the same drives with that file: the pulls it reports are from the
    # zeros (equal across tendons at the pretension), not from where each motor started
    run_service("tendons", f"socketcand_port={emulator.port}", f"spool_radius={SPOOL_R}",
                f"endpoints_json={EMULATOR_ENDPOINTS}", f"preload_tension={PRETENSION}",
                f"calibration_file={out}")
    pull = PRETENSION / STIFFNESS

    def at_pretension(m: arm_pb2.ArmState) -> bool:
        return m.fault == 0 and len(m.tendon_length) == 4 and all(
            abs(x - pull) < 1.5e-3 for x in m.tendon_length)

    st = bus.wait_for("arm/state", arm_pb2.ArmState, at_pretension, timeout=30.0)
    # without the file node 2 would read its 7 mm of loose cable more than node 1's -3 mm
    assert max(st.tendon_length) - min(st.tendon_length) < 2e-3
    assert st.tendon_tension == pytest.approx([PRETENSION] * 4, abs=1.0)


def _held(e: MotorEmulator, settle_s: float = 5.0) -> tuple[list[float], list[float]]:
    """Every axis in closed loop and its position steady over a 0.5 s window: (first, last)
    positions of that window. A drive settling onto its held set-point (slower on a loaded
    box) gets up to ``settle_s``; one left winding or paying out never steadies and fails."""
    sniffer = Sniffer(e.port)
    try:
        time.sleep(0.8)
        deadline = time.monotonic() + settle_s
        while True:
            t = time.monotonic()
            time.sleep(0.5)
            hb = sniffer.frames("Heartbeat", since=t)
            assert {int(f.sig["Axis_State"]) for f in hb} == {8}, "an axis left closed loop"
            enc = sniffer.frames("Get_Encoder_Estimates", since=t)
            first = {f.node: float(f.sig["Pos_Estimate"]) for f in reversed(enc)}
            last = {f.node: float(f.sig["Pos_Estimate"]) for f in enc}
            assert sorted(first) == [0, 1, 2, 3]
            moved = {n: abs(last[n] - first[n]) for n in first}
            if max(moved.values()) < 1e-4:
                break
            assert time.monotonic() < deadline, f"moved while held (rev in 0.5 s): {moved}"
    finally:
        sniffer.close()
    return [first[n] for n in range(4)], [last[n] for n in range(4)]


@pytest.mark.parametrize(("case", "extra", "says"), [
    ("torque limit", ("--torque-limit-nm", "0.02", "--knee-tension-n", "4"), "past the limit"),
    ("timeout", ("--timeout-s", "1.0"), "timed out"),
])
def test_a_fault_holds_the_motors_exits_2_and_writes_nothing(
        emulator: MotorEmulator, zenoh_router: str, safety_ok: object, tmp_path: Path,
        case: str, extra: tuple[str, ...], says: str) -> None:
    out = tmp_path / "tendons.yaml"
    p = _calibrate(zenoh_router, emulator, out, *extra, watchdog=False)
    assert p.returncode == 2, p.stderr
    assert says in p.stderr and p.stdout == ""
    assert not out.exists()
    first, _ = _held(emulator)
    # node 0 was the one winding, paid out first: it stopped between the pay-out (-5 mm) and
    # the knee tension (+4 mm of slack, then 8 mm to 4 N) and stays there (a drive left holding
    # its set-point, no watchdog configured)
    assert -0.006 / (2 * math.pi * SPOOL_R) < first[0] < 0.012 / (2 * math.pi * SPOOL_R)


def test_a_bent_arm_at_the_pretension_holds_exits_2_and_writes_nothing(
        emulator: MotorEmulator, zenoh_router: str, bus: Bus, safety_ok: object,
        tmp_path: Path) -> None:
    out = tmp_path / "tendons.yaml"
    arm = StraightArm(bus, tip_offset_m=0.03)  # 30 mm sideways: past the 10 mm limit
    try:  # the knees' precision is not what this checks: wound three times faster
        p = _calibrate(zenoh_router, emulator, out, watchdog=False, speed_m_s=0.03)
    finally:
        arm.close()
    assert p.returncode == 2, p.stderr
    assert "not straight" in p.stderr and "30.0 mm off" in p.stderr and p.stdout == ""
    assert not out.exists()
    first, _ = _held(emulator)
    # held at the pretension, not paid out nor wound on: each motor within 1 mm of tendon of
    # its knee plus the pretension's pull
    for n in range(4):
        want = (SLACK_M[n] + PRETENSION / STIFFNESS) / (2 * math.pi * SPOOL_R)
        assert abs(first[n] - want) < 1e-3 / (2 * math.pi * SPOOL_R), (n, first[n], want)


def test_without_safety_state_nothing_moves(emulator: MotorEmulator, zenoh_router: str,
                                            tmp_path: Path) -> None:
    out = tmp_path / "tendons.yaml"
    p = _calibrate(zenoh_router, emulator, out, "--safety-wait-s", "1.0")
    assert p.returncode == 2 and "no fresh safety/state OK" in p.stderr, p.stderr
    assert not out.exists()
    sniffer = Sniffer(emulator.port)
    try:
        time.sleep(0.5)
        hb = sniffer.frames("Heartbeat")
    finally:
        sniffer.close()
    assert hb and {int(f.sig["Axis_State"]) for f in hb} == {1}  # never enabled: IDLE
