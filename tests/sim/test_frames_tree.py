"""``tf/frames`` on real processes: the sim's tree from its truth, the frames service's from a
pose and strains through the model (the hardware route).

- The sim: composing the tree's edges from the root gives the uav, tip and camera poses that
  ``sim/truth`` of the same stamp carries (a separate message, built from the same step).
- The frames service: fed ``mocap/pose`` and ``arm/state`` over the bus, the composed tree is
  the world pose of every frame that the model's own full pass (``CoupledSystem.observe``) gives
  for that UAV pose and those strains; the edges carry the inputs' stamps. Without fresh inputs
  it publishes nothing and raises ``input_stale``; strains of the wrong length are counted.
  Without mocap (``uav_source=vehicle``) ``vehicle/state``'s pose places the UAV.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Iterator

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import arm_pb2, runtime_pb2, sim_pb2, vehicle_pb2
from services.runtime.tf import edges_of
from tdacm import frames, se3
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem
from tdacm.quat import R_to_quat, quat_to_R
from tests.support.bus import Bus
from tests.support.procs import start_router, start_service

START_TIMEOUT_S = 90.0  # the first start may JIT-compile the model's kernels
TOL = 1e-6  # m and rad: float64 poses through float64 protobuf fields; a wrong edge is cm off


def _drain(q: queue.Queue) -> list:
    out = []
    while True:
        try:
            out.append(q.get_nowait())
        except queue.Empty:
            return out


def _stamp(ts) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos


def _T(p, o) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_R(np.array([o.x, o.y, o.z, o.w]))
    T[:3, 3] = p.x, p.y, p.z
    return T


def _close(A: np.ndarray, B: np.ndarray, what: str) -> None:
    err = se3.log_se3(se3.inv(A) @ B)
    assert np.max(np.abs(err)) <= TOL, f"{what}: {err}"


@pytest.fixture(scope="module")
def endpoint() -> Iterator[str]:
    router, ep = start_router()
    try:
        yield ep
    finally:
        router.stop()


def test_the_sims_tree_is_its_truth(endpoint: str) -> None:
    proc = start_service("sim", endpoint, "rates.truth=30", "rates.frames=30", "rates.camera=0")
    bus = Bus(endpoint)
    try:
        try:
            bus.wait_for("sim/truth", sim_pb2.SimTruth, timeout=START_TIMEOUT_S)
        except TimeoutError:
            raise AssertionError(f"sim did not come up:\n{proc.output()[-3000:]}") from None
        qf = bus.subscribe("tf/frames", FrameTransforms)
        qt = bus.subscribe("sim/truth", sim_pb2.SimTruth)
        time.sleep(1.5)
        truths = {m.header.stamp_ns: m for m in _drain(qt)}
        pairs = [
            (f, truths[_stamp(f.transforms[0].timestamp)])
            for f in _drain(qf)
            if f.transforms and _stamp(f.transforms[0].timestamp) in truths
        ]
        assert len(pairs) >= 5, "tf/frames and sim/truth of the same stamps"
        for f, tr in pairs:
            edges = edges_of(f)
            assert [(e.parent, e.child) for e in edges] == [(p, c) for c, p in frames.PARENT.items()]
            assert {_stamp(t.timestamp) for t in f.transforms} == {tr.header.stamp_ns}
            w = frames.world_poses(tuple(edges))
            _close(w["uav"], _T(tr.uav.position, tr.uav.orientation), "uav")
            _close(w["tip"], _T(tr.tip.position, tr.tip.orientation), "tip")
            _close(w["camera"], _T(tr.camera.position, tr.camera.orientation), "camera")
    finally:
        bus.close()
        proc.stop()


def _mocap(T: np.ndarray, t_ns: int) -> FrameTransforms:
    m = FrameTransforms()
    tf = m.transforms.add(parent_frame_id="world", child_frame_id="uav")
    tf.timestamp.seconds, tf.timestamp.nanos = divmod(t_ns, 1_000_000_000)
    tf.translation.x, tf.translation.y, tf.translation.z = (float(c) for c in T[:3, 3])
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(c) for c in R_to_quat(T[:3, :3]))
    return m


def _feed(bus: Bus, T: np.ndarray, q: np.ndarray, seconds: float) -> tuple[int, int]:
    """Publish the pose and the strains at 50 Hz for ``seconds``; the last stamps sent."""
    t_end = time.monotonic() + seconds
    while True:
        t_pose = time.time_ns()
        bus.publish("mocap/pose", _mocap(T, t_pose))
        arm = arm_pb2.ArmState(q=q.tolist())
        arm.header.stamp_ns = t_arm = t_pose + 1000
        bus.publish("arm/state", arm)
        if time.monotonic() > t_end:
            return t_pose, t_arm
        time.sleep(0.02)


def _health(bus: Bus, pred) -> runtime_pb2.Health:
    return bus.wait_for("health/frames", runtime_pb2.Health, pred, timeout=10.0)


def _fault(h: runtime_pb2.Health, name: str) -> bool:
    return any(f.name == name and f.active for f in h.faults)


def test_the_frames_service_composes_pose_and_strains_through_the_model(endpoint: str) -> None:
    system = CoupledSystem(SimParams.preset("seed"))
    rng = np.random.default_rng(5)
    q = rng.normal(0.0, 0.01, system.n_q)
    q[list(system.strain_coords(["bend_y", "bend_z"]))] = (1.2, -0.7)  # rad/m: a bent arm
    T_w_uav = np.eye(4)
    T_w_uav[:3, :3] = se3.exp_so3(np.array([0.05, -0.1, 1.4]))
    T_w_uav[:3, 3] = (0.3, -0.8, 1.1)
    state = system.initial_state(
        p_w_uav=T_w_uav[:3, 3], quat_w_uav=R_to_quat(T_w_uav[:3, :3]), q=q, hover=False
    )
    obs = system.observe(state)  # the model's full pass: what the sim publishes as truth

    proc = start_service("frames", endpoint, "rate_hz=20", "stale_after_s=0.4")
    bus = Bus(endpoint)
    try:
        try:  # up, and nothing to publish yet
            h = _health(bus, lambda h: _fault(h, "input_stale"))
        except TimeoutError:
            raise AssertionError(f"frames did not come up:\n{proc.output()[-3000:]}") from None
        qf = bus.subscribe("tf/frames", FrameTransforms)
        t_pose, _ = _feed(bus, T_w_uav, q, 2.0)
        got = _drain(qf)
        assert len(got) >= 10, f"{len(got)} trees in 2 s at 20 Hz:\n{proc.output()[-2000:]}"
        last = got[-1]
        w = frames.world_poses(tuple(edges_of(last)))
        for name, T in (
            ("uav", obs.T_w_uav),
            ("arm_base", obs.T_w_base),
            ("tip", obs.T_w_tip),
            ("camera", obs.T_w_cam),
            ("ft", obs.T_w_ft),
        ):
            _close(w[name], T, name)
        stamps = {t.child_frame_id: _stamp(t.timestamp) for t in last.transforms}
        assert t_pose - 200_000_000 < stamps["uav"] <= t_pose  # the pose's own stamp
        assert stamps["camera"] == stamps["tip"] == stamps["uav"] + 1000  # the arm state's

        # inputs gone: no tree from a stale pose, and the fault says why
        _health(bus, lambda h: _fault(h, "input_stale") and h.counters["stale_skips"] > 0)
        _drain(qf)
        time.sleep(0.5)
        assert not _drain(qf), "a tree from stale inputs"

        # strains that do not fit the model are dropped and counted
        bad = arm_pb2.ArmState(q=[0.0] * (system.n_q + 1))
        bad.header.stamp_ns = time.time_ns()
        bus.publish("arm/state", bad)
        h = _health(bus, lambda h: h.counters["arm_state_mismatch"] >= 1)
        assert _fault(h, "input_stale")
    finally:
        bus.close()
        assert proc.stop() == 0, proc.output()[-2000:]


def test_without_mocap_the_vehicles_pose_places_the_uav(endpoint: str) -> None:
    """``uav_source=vehicle``: world -> uav is ``vehicle/state``'s pose, with its stamp."""
    system = CoupledSystem(SimParams.preset("seed"))
    proc = start_service("frames", endpoint, "rate_hz=20", "uav_source=vehicle")
    bus = Bus(endpoint)
    try:
        try:
            _health(bus, lambda h: _fault(h, "input_stale"))
        except TimeoutError:
            raise AssertionError(f"frames did not come up:\n{proc.output()[-3000:]}") from None
        qf = bus.subscribe("tf/frames", FrameTransforms)
        vs = vehicle_pb2.VehicleState()
        vs.pose.position.x, vs.pose.position.y, vs.pose.position.z = 0.2, -0.5, 1.3
        vs.pose.orientation.z, vs.pose.orientation.w = np.sin(0.3), np.cos(0.3)  # yaw 0.6 rad
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            vs.header.stamp_ns = time.time_ns()
            bus.publish("vehicle/state", vs)
            arm = arm_pb2.ArmState(q=[0.0] * system.n_q)
            arm.header.stamp_ns = vs.header.stamp_ns
            bus.publish("arm/state", arm)
            time.sleep(0.02)
        got = _drain(qf)
        assert got, proc.output()[-2000:]
        w = frames.world_poses(tuple(edges_of(got[-1])))
        _close(w["uav"], _T(vs.pose.position, vs.pose.orientation), "uav")
        # a straight arm: the tip is L along the arm base's x
        tip_in_base = se3.inv(w["arm_base"]) @ w["tip"]
        np.testing.assert_allclose(tip_in_base[:3, 3], [system.params.arm.length, 0, 0], atol=1e-9)
    finally:
        bus.close()
        assert proc.stop() == 0, proc.output()[-2000:]
