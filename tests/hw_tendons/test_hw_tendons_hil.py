"""Hardware in the loop: the motor emulator with ``source: bus`` publishes the tendon
displacements it is driven to (for the simulator) and loads its motors with the tendon
tensions of ``sim/truth``."""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import can
import pytest

from schemas import arm_pb2, sim_pb2
from services.tendons.odrive_can import CanSimple
from tdacm.devices import odrive as od
from tests.support.bus import Bus

SPOOL_R = 0.01
TRUTH_TENSION = 10.0  # N, from the "simulator"
TARGET_REV = 0.1
PULL_TOL = 2e-4
TORQUE_TOL = 3e-3  # N m: Coulomb friction of the emulated axis + loop error
TIMEOUT_S = 20.0  # generous: only a failing run waits it out


class _Truth:
    """The simulator's sim/truth, published every 20 ms from a thread once started."""

    def __init__(self, bus: Bus, msg: sim_pb2.SimTruth) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(bus, msg), daemon=True)

    def _run(self, bus: Bus, msg: sim_pb2.SimTruth) -> None:
        while not self._stop.wait(0.02):
            bus.publish("sim/truth", msg)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()


class _Node0:
    """A CAN Simple client of node 0 on the emulator's socketcand hub."""

    def __init__(self, info: dict[str, object]) -> None:
        self.client = can.Bus(interface="socketcand", host=info["host"], port=info["port"],
                              channel="can0")
        self.cs = CanSimple()

    def send(self, name: str, **sig: float) -> None:
        i, d = self.cs.encode(0, name, **sig)
        self.client.send(can.Message(arbitration_id=i, data=d, is_extended_id=False))

    def closed_loop(self) -> None:
        self.send("Set_Controller_Mode", Control_Mode=3, Input_Mode=1)
        self.send("Set_Axis_State", Axis_Requested_State=int(od.AxisState.CLOSED_LOOP_CONTROL))

    def torque_at(self, rev: float, want: float, deadline: float) -> float | None:
        """Holds ``rev`` until Get_Torques reports ``want`` (N m) or the deadline; the last
        torque seen."""
        torque = None
        while time.monotonic() < deadline and (torque is None or abs(torque - want) > TORQUE_TOL):
            self.send("Set_Input_Pos", Input_Pos=rev, Vel_FF=0.0, Torque_FF=0.0)
            f = self.client.recv(0.05)
            if f is not None:
                node, name, sig = self.cs.decode(f.arbitration_id, bytes(f.data))
                if node == 0 and name == "Get_Torques":
                    torque = sig["Torque_Estimate"]
        return torque

    def close(self) -> None:
        self.client.shutdown()


@contextlib.contextmanager
def _emulator(zenoh_router: str, *sets: str) -> Iterator[dict[str, object]]:
    """The motor emulator (one node, source=bus) in its own process; yields its first line."""
    argv = [sys.executable, "-m", "services.cli.main", "run", "tendons.emulator",
            "--log-level", "WARNING", "--set", "source=bus",
            "--set", f"zenoh.connect=['{zenoh_router}']", "--set", "motors.node_ids=[0]",
            "--set", f"motors.axis.spool_radius={SPOOL_R}",
            *[a for kv in sets for a in ("--set", kv)]]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        yield json.loads(proc.stdout.readline())
    finally:
        proc.terminate()
        assert proc.wait(10) == 0


def test_bus_source_publishes_displacements_and_takes_truth_tensions(zenoh_router: str,
                                                                     bus: Bus) -> None:
    # the simulator's tendon tension (an idle spool would run away)
    truth = _Truth(bus, sim_pb2.SimTruth(tendon_tension=[TRUTH_TENSION]))
    with _emulator(zenoh_router) as info:
        node = _Node0(info)
        try:
            node.closed_loop()
            node.send("Set_Input_Pos", Input_Pos=0.0, Vel_FF=0.0, Torque_FF=0.0)
            time.sleep(0.3)
            truth.start()
            want = 2 * math.pi * SPOOL_R * TARGET_REV
            deadline = time.monotonic() + TIMEOUT_S
            cmd = None
            while time.monotonic() < deadline:
                node.send("Set_Input_Pos", Input_Pos=TARGET_REV, Vel_FF=0.0, Torque_FF=0.0)
                try:
                    cmd = bus.wait_for("hil/arm/cmd", arm_pb2.ArmCommand, timeout=0.5)
                except TimeoutError:
                    continue
                if abs(cmd.values[0] - want) < PULL_TOL:
                    break
            assert cmd is not None and cmd.mode == arm_pb2.ArmCommand.TENDON_DISPLACEMENT
            assert cmd.values[0] == pytest.approx(want, abs=PULL_TOL)
            torque = node.torque_at(TARGET_REV, TRUTH_TENSION * SPOOL_R, deadline)
            # the motor holds the simulator's tension on its spool, not the spring model's
            assert torque == pytest.approx(TRUTH_TENSION * SPOOL_R, abs=TORQUE_TOL)
        finally:
            node.close()
            truth.stop()


SIM_K = 2000.0  # N/m: the simulator's tendon, given to the emulator
SIM_TENSION, SIM_PULL = 3.0, -0.002  # N at m: the simulator's sample (7 N at the spool's 0)


def test_truth_pulls_make_the_tension_the_local_stretch(zenoh_router: str, bus: Bus) -> None:
    """With the simulator's spool pull in sim/truth, each motor feels T_sim + k_t (pull -
    pull_sim): an idle spool is back-driven only until its tendon goes slack (past pull_sim -
    T_sim / k_t by what it coasts), and a held one carries the stretch it adds."""
    truth = _Truth(bus, sim_pb2.SimTruth(tendon_tension=[SIM_TENSION],
                                         tendon_displacement=[SIM_PULL]))
    with _emulator(zenoh_router, f"motors.axis.tendon_stiffness={SIM_K}") as info:
        truth.start()
        try:
            slack = SIM_PULL - SIM_TENSION / SIM_K
            deadline = time.monotonic() + TIMEOUT_S
            pulls: list[float] = []
            while time.monotonic() < deadline:  # idle: back-driven to slack, then still
                cmd = bus.wait_for("hil/arm/cmd", arm_pb2.ArmCommand, timeout=TIMEOUT_S)
                pulls = [*pulls[-19:], cmd.values[0]]
                if len(pulls) == 20 and max(pulls) - min(pulls) < 1e-6:
                    break
            assert len(pulls) == 20 and max(pulls) - min(pulls) < 1e-6  # stopped
            assert -0.05 < pulls[-1] < slack + PULL_TOL  # slack (it coasts a little), not run away
            node = _Node0(info)
            target = 0.0  # m: 2 mm past the simulator's pull
            want = (SIM_TENSION + SIM_K * (target - SIM_PULL)) * SPOOL_R
            try:
                node.closed_loop()
                torque = node.torque_at(target / (2 * math.pi * SPOOL_R), want, deadline)
                assert torque == pytest.approx(want, abs=TORQUE_TOL)
            finally:
                node.close()
        finally:
            truth.stop()
