"""The force service with ``calibration_file`` (ft.yaml) against the Net F/T emulator.

The emulator reads bias + tool weight (at a known sensor orientation) + a small external wrench;
mocap/pose carries the tip's orientation. The service must publish the external wrench only,
follow a change of orientation, and say ``orientation_stale`` when the poses stop.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from scipy.spatial.transform import Rotation

from schemas import force_pb2, runtime_pb2
from tdacm.calibration import ft
from tdacm.quat import quat_to_R
from tests.support.bus import Bus
from tests.support.procs import Proc

T_TIP_FT_Q = (0.5, 0.5, 0.5, 0.5)    # the service's default T_tip_ft rotation
CAL = ft.FtCalibration(bias=np.array([0.01, -0.02, 0.005, 0.8, -1.2, 2.5]), mass_kg=0.3,
                       com_m=np.array([0.002, -0.004, 0.03]))
F_EXT = np.array([0.001, -0.002, 0.0005, 0.2, -0.1, 0.4])   # [m (N m); f (N)] in ft
TOL = 2e-5
"""N, N m: counts are 1e-6 N and 1e-3 N mm, plus the float32 of the quaternion on the wire."""
WAIT_S = 20.0


@pytest.fixture(scope="module")
def emulator() -> Iterator[dict[str, int]]:
    p = subprocess.Popen([sys.executable, "-m", "services.force.emulator", "--set",
                          "log_level=WARNING", "--set", "rate_hz=500"], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout is not None
    ports = json.loads(p.stdout.readline())
    yield ports
    p.terminate()
    p.wait(10)


def set_wrench(ports: dict[str, int], W: np.ndarray) -> None:
    q = "&".join(f"{k}={v!r}" for k, v in zip(("tx", "ty", "tz", "fx", "fy", "fz"),
                                                 W.tolist(), strict=True))
    urllib.request.urlopen(f"http://127.0.0.1:{ports['http_port']}/tdacm/wrench?{q}",
                           timeout=5).read()


def as_vec(m: force_pb2.WrenchStamped) -> np.ndarray:
    a, li = m.wrench.angular, m.wrench.linear
    return np.array([a.x, a.y, a.z, li.x, li.y, li.z])


def fault(h: runtime_pb2.Health, name: str) -> runtime_pb2.Fault | None:
    return next((f for f in h.faults if f.name == name), None)


class PosePublisher:
    """mocap/pose with the tip at ``q_world_tip`` at 50 Hz, on a thread, until ``stop()``."""

    def __init__(self, bus: Bus) -> None:
        self.bus, self.q = bus, None
        self.done = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        while not self.done.wait(0.02):
            if self.q is not None:
                m = FrameTransforms()
                tf = m.transforms.add(parent_frame_id="world", child_frame_id="tip")
                tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = self.q
                self.bus.publish("mocap/pose", m)

    def stop(self) -> None:
        self.done.set()
        self.thread.join(5)


def R_world_ft(q_world_tip: tuple[float, ...]) -> np.ndarray:
    return quat_to_R(np.array(q_world_tip)) @ quat_to_R(np.array(T_TIP_FT_Q))


def test_force_service_subtracts_bias_and_tool_weight(emulator: dict[str, int], bus: Bus,
                                                      run_service: Callable[..., Proc],
                                                      tmp_path: Path) -> None:
    path = tmp_path / "ft.yaml"
    path.write_text(ft.to_yaml(CAL))
    rng = np.random.default_rng(4)
    q1, q2 = (tuple(Rotation.random(random_state=rng).as_quat().tolist()) for _ in range(2))
    set_wrench(emulator, CAL.bias + ft.gravity_wrench(CAL, R_world_ft(q1)) + F_EXT)
    svc = run_service("force", f"rdt_port={emulator['rdt_port']}",
                      f"http_port={emulator['http_port']}", f"calibration_file={path}",
                      "orientation_stale_s=0.2")
    poses = PosePublisher(bus)
    try:
        # no pose yet: bias only, and the fault says why
        try:
            h = bus.wait_for("health/force", runtime_pb2.Health,
                             lambda h: bool((f := fault(h, "orientation_stale")) and f.active),
                             WAIT_S)
        except TimeoutError:
            pytest.fail(f"no orientation_stale fault:\n{svc.output()}")
        assert h.counters["uncompensated"] > 0

        def near(F: np.ndarray) -> Callable[[force_pb2.WrenchStamped], bool]:
            return lambda m: bool(np.allclose(as_vec(m), F, atol=TOL))

        poses.q = q1
        bus.wait_for("force/wrench", force_pb2.WrenchStamped, near(F_EXT), WAIT_S)
        bus.wait_for("health/force", runtime_pb2.Health,
                     lambda h: not fault(h, "orientation_stale").active, WAIT_S)
        # a new orientation: the sensor reads the tool's weight elsewhere, the output stays
        set_wrench(emulator, CAL.bias + ft.gravity_wrench(CAL, R_world_ft(q2)) + F_EXT)
        poses.q = q2
        bus.wait_for("force/wrench", force_pb2.WrenchStamped, near(F_EXT), WAIT_S)
        # the weight moved by much more than the tolerance between the two orientations
        assert np.abs(ft.gravity_wrench(CAL, R_world_ft(q1))
                      - ft.gravity_wrench(CAL, R_world_ft(q2))).max() > 0.1
    finally:
        poses.stop()
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: bool((f := fault(h, "orientation_stale")) and f.active), WAIT_S)
    assert svc.alive()


# ------------------------------------------------------------- tdacm calibrate ft --from-bus

TOOL = ft.FtCalibration(bias=np.array([0.004, -0.003, 0.002, 0.6, -0.4, 1.1]), mass_kg=0.25,
                        com_m=np.array([0.003, 0.006, 0.04]))
MASS_REL_TOL = 0.02
COM_TOL_M = 2e-3
"""The issue's bars, as in tests/calibration."""


class HoldingPoses(PosePublisher):
    """Cycles the tip through ``quats``, holding each ``hold_s`` (then jumps to the next)."""

    def __init__(self, bus: Bus, quats: list[tuple[float, ...]], hold_s: float) -> None:
        self.quats, self.hold_s, self.t0 = quats, hold_s, None
        super().__init__(bus)

    def run(self) -> None:
        import time

        t0 = time.monotonic()
        while not self.done.wait(0.01):
            k = int((time.monotonic() - t0) / self.hold_s) % len(self.quats)
            self.q = self.quats[k]
            m = FrameTransforms()
            tf = m.transforms.add(parent_frame_id="world", child_frame_id="tip")
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = self.q
            self.bus.publish("mocap/pose", m)


def _tool_stack(run_service: Callable[..., Proc]) -> None:
    from tests.support.procs import free_port

    rdt, http, tcp = free_port(), free_port(), free_port()
    run_service("force.emulator", "source=bus", "bus_input=tool", f"rdt_port={rdt}",
                f"http_port={http}", f"tcp_port={tcp}", "rate_hz=500", "noise_counts=20000",
                f"tool_bias={TOOL.bias.tolist()}", f"tool_mass_kg={TOOL.mass_kg}",
                f"tool_com_m={TOOL.com_m.tolist()}")
    run_service("force", f"rdt_port={rdt}", f"http_port={http}", f"tcp_port={tcp}")


def _calibrate(zenoh_router: str, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services.cli.main", "calibrate", "ft",
                           "--from-bus", "--connect", zenoh_router, "--hold-s", "0.4",
                           "--out", str(out), "--json", *extra],
                          capture_output=True, text=True, timeout=90)


def test_calibrate_ft_from_bus_against_the_emulator_with_a_tool(
        bus: Bus, run_service: Callable[..., Proc], zenoh_router: str, tmp_path: Path) -> None:
    _tool_stack(run_service)
    # tool down, and tilted 90 deg four ways, and up: each held 1.5 s; a hold is decided 0.9 s
    # into it (--hold-s 0.8), so wrenches that lag the poses by up to 0.9 s (the emulator's
    # bus input and the force service on a loaded machine) still sample their own orientation
    quats = [tuple(Rotation.from_euler("xy", e, degrees=True).as_quat().tolist())
             for e in ([0, 0], [90, 0], [0, 90], [-90, 0], [0, -90], [180, 0])]
    poses = HoldingPoses(bus, quats, 1.5)
    try:
        bus.wait_for("force/wrench", force_pb2.WrenchStamped, timeout=WAIT_S)
        out = tmp_path / "ft.yaml"
        r = _calibrate(zenoh_router, out, "--orientations", "6", "--timeout-s", "60",
                       "--hold-s", "0.8")
    finally:
        poses.stop()
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["n_samples"] == 6 and res["source"] == "bus"
    assert "6/6 orientations" in r.stderr
    cal = ft.from_yaml(out.read_text())
    assert abs(cal.mass_kg / TOOL.mass_kg - 1.0) < MASS_REL_TOL
    assert np.linalg.norm(cal.com_m - TOOL.com_m) < COM_TOL_M
    assert np.abs(cal.bias - TOOL.bias).max() < 0.05


def test_calibrate_ft_from_bus_refuses_orientations_that_do_not_span_gravity(
        bus: Bus, run_service: Callable[..., Proc], zenoh_router: str, tmp_path: Path) -> None:
    _tool_stack(run_service)
    # the operator wobbles the tip by 5 deg only: one hold is kept, the others are too close
    quats = [tuple(Rotation.from_euler("x", a, degrees=True).as_quat().tolist())
             for a in (30, 35)]
    poses = HoldingPoses(bus, quats, 0.8)
    try:
        bus.wait_for("force/wrench", force_pb2.WrenchStamped, timeout=WAIT_S)
        out = tmp_path / "ft.yaml"
        r = _calibrate(zenoh_router, out, "--orientations", "4", "--timeout-s", "4")
    finally:
        poses.stop()
    assert r.returncode == 2
    assert "1 of 4 orientations held" in r.stderr and "too close" in r.stderr
    assert not out.exists()


def test_force_service_takes_the_orientation_from_the_model(
        emulator: dict[str, int], bus: Bus, run_service: Callable[..., Proc],
        tmp_path: Path) -> None:
    """No markers on the tip: vehicle/state and a bent arm's arm/state give R_world_ft."""
    from schemas import arm_pb2, vehicle_pb2
    from tdacm.model import CoupledSystem, SimParams

    system = CoupledSystem(SimParams.preset("seed"))
    q = np.zeros(system.n_q)
    q[1], q[2] = 2.0, -1.5   # bent in both planes (1/m)
    quat_uav = Rotation.from_euler("z", 70, degrees=True).as_quat()
    st = system.state_from(system.initial_state(), p_w_uav=[0.1, -0.7, 1.0],
                           quat_w_uav=quat_uav, q=q)
    R_w_ft = system.pose(st, "tip")[:3, :3] @ quat_to_R(np.array(T_TIP_FT_Q))
    # the bend matters: the straight arm's orientation would leave a visible weight error
    straight = system.state_from(st, q=np.zeros(system.n_q))
    R_straight = system.pose(straight, "tip")[:3, :3] @ quat_to_R(np.array(T_TIP_FT_Q))
    assert np.abs(ft.gravity_wrench(CAL, R_w_ft) - ft.gravity_wrench(CAL, R_straight)).max() > 0.1
    path = tmp_path / "ft.yaml"
    path.write_text(ft.to_yaml(CAL))
    set_wrench(emulator, CAL.bias + ft.gravity_wrench(CAL, R_w_ft) + F_EXT)
    svc = run_service("force", f"rdt_port={emulator['rdt_port']}",
                      f"http_port={emulator['http_port']}", f"calibration_file={path}",
                      "orientation_source=model", "model_preset=seed", "orientation_stale_s=0.5")
    done = threading.Event()

    def publish() -> None:
        while not done.wait(0.02):
            v = vehicle_pb2.VehicleState()
            v.pose.position.x, v.pose.position.y, v.pose.position.z = 0.1, -0.7, 1.0
            o = v.pose.orientation
            o.x, o.y, o.z, o.w = quat_uav
            bus.publish("vehicle/state", v)
            bus.publish("arm/state", arm_pb2.ArmState(q=q.tolist()))

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    try:
        try:
            bus.wait_for("force/wrench", force_pb2.WrenchStamped,
                         lambda m: bool(np.allclose(as_vec(m), F_EXT, atol=TOL)), WAIT_S)
        except TimeoutError:
            pytest.fail(f"no compensated wrench:\n{svc.output()}")
        bus.wait_for("health/force", runtime_pb2.Health,
                     lambda h: not fault(h, "orientation_stale").active, WAIT_S)
    finally:
        done.set()
        th.join(5)
