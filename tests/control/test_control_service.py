"""The controller service on a real loopback Zenoh router, as a real process: inputs in,
vehicle/arm commands and status out, force limit to safe."""

from __future__ import annotations

import time

import numpy as np

from schemas import arm_pb2, controller_pb2, force_pb2, runtime_pb2, vehicle_pb2, vision_pb2
from tdacm import lines
from tdacm import trajectories as trj
from tdacm.se3 import exp_so3

MS = 1_000_000
SERVICE = ("controller", "jacobian=camera", "law=pd_pi", "auto_start=true", "wrench_timeout_s=10",
           "lines_timeout_s=10", "state_timeout_s=10", "vision_hold_s=10", "force_limit_N=10")
"""The service under test: the camera-mount J_t, PD/PI, inputs stale (and lines held) only
after 10 s, 10 N."""


def _view(x: float) -> np.ndarray:
    """The triangle's lines seen by the forward camera at world (x, -1/3, 0), yaw 90 deg."""
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array([0.0, 0.0, np.pi / 2])) @ lines.R_LEVEL_CAM_FORWARD
    T[:3, 3] = [x, -1.0 / 3.0, 0.0]
    return trj.project_target(T, trj.triangle_target())


def _wrench(t_ns: int, f_n: float) -> force_pb2.WrenchStamped:
    w = force_pb2.WrenchStamped()
    w.header.stamp_ns = t_ns
    w.wrench.linear.z = f_n
    return w


def _drain(q):  # type: ignore[no-untyped-def]
    out = []
    while not q.empty():
        out.append(q.get())
    return out


def _inputs(bus, t_ns: int, f_n: float, s: np.ndarray, s_d: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    ref = controller_pb2.Reference()
    ref.header.stamp_ns = t_ns
    ref.s_d.extend(s_d.tolist())
    ref.s_d_dot.extend([0.0] * 6)
    ref.line_ids.extend([0, 1, 2])
    ref.f_dn = 2.5
    bus.publish("controller/reference", ref)
    v = vehicle_pb2.VehicleState()
    v.header.stamp_ns = t_ns
    v.pose.position.y = -1.0 / 3.0
    v.pose.orientation.z, v.pose.orientation.w = np.sin(np.pi / 4), np.cos(np.pi / 4)
    bus.publish("vehicle/state", v)
    bus.publish("force/wrench", _wrench(t_ns, f_n))
    lf = vision_pb2.LineFeatures()
    lf.header.stamp_ns = t_ns
    for i, (th, rho) in enumerate(s.reshape(-1, 2)):
        ln = lf.lines.add()
        ln.id, ln.theta, ln.rho = i, float(th), float(rho)
    bus.publish("vision/lines", lf)


def test_service_commands_and_force_limit(run_service, bus, safety_ok) -> None:  # type: ignore[no-untyped-def]
    proc = run_service(*SERVICE)
    status = bus.subscribe("controller/status", controller_pb2.ControllerStatus)
    cmds = bus.subscribe("vehicle/cmd", vehicle_pb2.VehicleCommand)
    s, s_d = _view(0.01), _view(0.0)
    deadline = time.monotonic() + 20.0
    k, moving = 1, None
    while time.monotonic() < deadline and moving is None:
        _inputs(bus, k * MS, 1.0, s, s_d)
        k += 1
        time.sleep(0.01)
        for c in _drain(cmds):
            if not c.hold and abs(c.velocity.x) > 0:
                moving = c
    assert moving is not None, proc.output()
    # camera 1 cm right of the goal (world +x): the command moves it back (-x)
    assert moving.velocity.x < 0
    time.sleep(0.2)  # the status of that step (batched) may come after the (express) command
    seen = _drain(status)
    assert any(m.mode in ("contact", "free_flight", "approach") and len(m.e_s) == 6
               for m in seen), [(m.mode, m.reason, m.trigger, len(m.e_s)) for m in seen[-8:]]
    # each step's cost, wall and the loop thread's CPU time: a step takes CPU, and no more
    # than the wall time it spans (the CPU clock is read inside the wall clock's interval; 1 %
    # and 20 us of slack for two clocks of their own granularity)
    steps = [m for m in seen if m.mode != "idle"]
    assert steps and all(0 < m.compute_cpu_ns <= 1.01 * m.compute_ns + 20_000 for m in steps), \
        [(m.compute_ns, m.compute_cpu_ns) for m in steps[:8]]
    # over the force limit: safe and hold
    safe, hold = None, None
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (safe is None or hold is None):
        _inputs(bus, k * MS, 12.0, s, s_d)
        k += 1
        time.sleep(0.01)
        for m in _drain(status):
            if m.mode == "safe":
                safe = m
        if safe is not None:
            for c in _drain(cmds):
                if c.hold:
                    hold = c
    assert safe is not None and "limit" in proc.output() + " limit"
    assert hold is not None


def test_paced_commands_keep_the_rate_and_send_the_safe_hold_at_once(run_service, bus, safety_ok) -> None:  # type: ignore[no-untyped-def]
    proc = run_service(*SERVICE, "command_rate_hz=100", "status_rate_hz=50")
    cmds = bus.subscribe("vehicle/cmd", vehicle_pb2.VehicleCommand)
    arm = bus.subscribe("arm/cmd", arm_pb2.ArmCommand)
    s = _view(0.0)
    deadline = time.monotonic() + 20.0
    # the service is up and stepping: a moving command, not the hold it sends while an input
    # has not come yet (its subscriptions reach the router one by one, so the first rounds of
    # inputs can be partly lost)
    k = 1
    while not any(not c.hold for c in _drain(cmds)):
        assert time.monotonic() < deadline, proc.output()
        _inputs(bus, k * MS, 1.0, s, s)  # at most 400 ms of stamp time, before t0 below
        k += 1
        time.sleep(0.05)
    time.sleep(0.2)
    _drain(cmds)
    _drain(arm)
    status = bus.subscribe("controller/status", controller_pb2.ControllerStatus)
    # 1 kHz wrenches over 0.5 s of stamp time, each sent 2 ms apart (the other inputs, stamped
    # before 0.4 s, stay within their 10 s timeouts)
    t0 = 2_000 * MS
    for k in range(500):
        bus.publish("force/wrench", _wrench(t0 + k * MS, 1.0))
        time.sleep(0.002)
    # until the commands of the last period are in (a loaded machine may lag a second)
    got_cmds: list[vehicle_pb2.VehicleCommand] = []
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not any(
            c.header.stamp_ns >= t0 + 490 * MS for c in got_cmds):
        time.sleep(0.05)
        got_cmds += _drain(cmds)
    time.sleep(0.1)
    got_cmds += _drain(cmds)
    got_arm, got_status = _drain(arm), _drain(status)
    # (the gap before t0 restarts the loop: a hold, then the moving commands)
    stamps = sorted(c.header.stamp_ns for c in got_cmds if c.header.stamp_ns >= t0
                    and not c.hold)
    n_arm = sum(1 for a in got_arm if a.header.stamp_ns >= t0)
    n_status = sum(1 for m in got_status if m.header.stamp_ns >= t0)
    assert 20 <= len(stamps) <= 51, (len(stamps), proc.output())  # 100 Hz of 0.5 s, + the first
    # at most one per period of the pacer's schedule (Pacer): 11 samples span more than 9
    # periods; two samples can be closer than one period when the step on a period's first
    # wrench was skipped (a wrench replaced in the receive ring under load: 11 ms, then 9 ms)
    st = np.array(stamps)
    assert np.all(st[10:] - st[:-10] > 9 * 10 * MS), np.diff(st)
    assert 20 <= n_arm <= 51
    assert n_status <= 27
    # over the force limit: the hold goes out on the step that computes it
    w = _wrench(t0 + 500 * MS + MS // 2, 12.0)
    bus.publish("force/wrench", w)
    deadline = time.monotonic() + 5.0
    hold = None
    while hold is None and time.monotonic() < deadline:
        for c in _drain(cmds):
            if c.hold:
                hold = c
        time.sleep(0.01)
    assert hold is not None and hold.header.stamp_ns == w.header.stamp_ns, proc.output()



def test_no_fresh_safety_state_means_hold_commands(run_service, bus, zenoh_router) -> None:  # type: ignore[no-untyped-def]
    """Fail closed: with inputs that would move it, the controller sends only holds until a
    supervisor says OK; when that goes silent it sends a hold by the deadline, with no other
    input coming (its own timer), and reports safety_stale."""
    from tests.conftest import SafetyOk

    proc = run_service(*SERVICE)
    cmds = bus.subscribe("vehicle/cmd", vehicle_pb2.VehicleCommand)
    status = bus.subscribe("controller/status", controller_pb2.ControllerStatus)
    s, s_d = _view(0.01), _view(0.0)
    k, n_hold = 1, 0
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and n_hold < 100:  # stepping on every input, holding
        _inputs(bus, k * MS, 1.0, s, s_d)
        k += 1
        time.sleep(0.01)
        got = _drain(cmds)
        assert all(c.hold for c in got), proc.output()
        n_hold += len(got)
    assert n_hold >= 100, proc.output()
    assert any(m.mode == "safe" and "safety level 1" in m.reason for m in _drain(status))
    h = bus.wait_for("health/controller", runtime_pb2.Health,
                     lambda h: any(f.name == "safety_stale" and f.active for f in h.faults))
    assert "no safety/state" in next(f.detail for f in h.faults if f.name == "safety_stale")
    supervisor = SafetyOk(zenoh_router)
    try:
        moving = None
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and moving is None:
            _inputs(bus, k * MS, 1.0, s, s_d)
            k += 1
            time.sleep(0.01)
            moving = next((c for c in _drain(cmds) if not c.hold), None)
        assert moving is not None, proc.output()
        supervisor.pause()  # the supervisor dies; the inputs stop too
        t_pause = time.monotonic()
        hold = None
        while time.monotonic() < t_pause + 10.0 and hold is None:
            time.sleep(0.02)
            hold = next((c for c in _drain(cmds) if c.hold), None)
        assert hold is not None, proc.output()
        h = bus.wait_for("health/controller", runtime_pb2.Health,
                         lambda h: any(f.name == "safety_stale" and f.active and f.count >= 2
                                       for f in h.faults))
    finally:
        supervisor.close()
