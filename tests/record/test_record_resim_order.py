"""Resim of the controller: which trigger a live step ran on, when the stamp cannot tell.

A lines message and a wrench sensed in the same millisecond have the same stamp. If the
service's receive ring replaced that lines message (the next image came before the loop took
it), no step ran on it and no step held it; if it came in the same pass as the wrench, it was
a no-op (dt = 0) that the following steps held. Each status names the lines and the wrench its
step held (``lines_seq``, ``wrench_seq``), and resim feeds the no-op and leaves out the replaced
one. The "live" log here is made by the service's own handlers (the resim target itself) fed
the way the live loop was, with a replaced lines message and a no-op one at coinciding stamps
(and, in the last test, the supervisor's HOLD and OK).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from schemas import controller_pb2, force_pb2, safety_pb2, vehicle_pb2, vision_pb2
from services.recorder.resim import load_target, resim
from services.recorder.writer import McapFileSink, Recorder

SETS = ["auto_start=true", "jacobian=camera"]
S_D = [(0.3, 0.05), (2.4, -0.02), (-1.9, 0.04)]
REPLACED_MS, NOOP_MS = 495, 825  # lines and wrench share these stamps (multiples of 5 and 33)
MS = 1_000_000


HOLD_MS, OK_MS = 300, 400  # the supervisor's HOLD and, after the operator's reset, its OK


TURN_MS = 700  # the vehicle state of this millisecond turns the UAV (yaw 0.3 rad)


def _reference() -> controller_pb2.Reference:
    """The set-point: the three lines S_D at rest and a normal force of 2.5 N."""
    ref = controller_pb2.Reference(line_ids=[0, 1, 2], f_dn=2.5)
    for th, rho in S_D:
        ref.s_d.extend([th, rho])
        ref.s_d_dot.extend([0.0, 0.0])
    return ref


def _vehicle() -> vehicle_pb2.VehicleState:
    """An armed, offboard UAV hovering level at 1 m."""
    veh = vehicle_pb2.VehicleState(mode="SIM", armed=True, offboard=True, link_ok=True)
    veh.pose.position.z, veh.pose.orientation.w = 1.0, 1.0
    return veh


def _wrench(ms: int) -> force_pb2.WrenchStamped:
    """The sensed wrench at millisecond ``ms``: a normal force of 2.0 +- 0.5 N."""
    w = force_pb2.WrenchStamped()
    w.wrench.linear.z = 2.0 + 0.5 * math.sin(ms * 0.01)
    return w


def _lines(ms: int) -> vision_pb2.LineFeatures:
    """The lines seen at millisecond ``ms``: S_D plus an error that decays in ~1 s."""
    lf = vision_pb2.LineFeatures(n_reference=3, backend="test")
    for i, (th, rho) in enumerate(S_D):
        d = math.exp(-ms / 1000.0)
        lf.lines.add(id=i, theta=th + 0.05 * d + 0.01 * math.sin(ms), rho=rho - 0.01 * d,
                     score=1.0)
    return lf


def _live_log(path: Path, strip_provenance: bool = False, safety: bool = False,
              late_vehicle: bool = False) -> int:
    """Returns how many logged inputs the live service never ran on. ``safety``: the
    supervisor says HOLD at HOLD_MS (a step: the core holds) and OK at OK_MS (no step: the
    core's next trigger starts it again). ``late_vehicle``: the service takes TURN_MS's
    vehicle state before that millisecond's wrench, the recorder gets it after (two
    subscribers of one router need not see two publishers' samples in the same order)."""
    live = load_target("controller", SETS)
    rec = Recorder(McapFileSink(path))
    seq: dict[str, int] = {}
    t0 = 10_000 * MS

    def log(topic: str, msg, log_time: int, transport_seq: int | None = None) -> None:
        rec.offer("tdacm/acm1/" + topic, topic, msg.DESCRIPTOR.full_name,
                  msg.SerializeToString(), log_time,
                  transport_seq if transport_seq is not None else msg.header.seq)

    def inp(topic: str, msg, stamp: int) -> None:
        seq[topic] = seq.get(topic, 0) + 1
        msg.header.stamp_ns, msg.header.seq = stamp, seq[topic]

    def run(topic: str, msg, at: int) -> None:
        for out_topic, out in live.feed(topic, msg):
            if strip_provenance and out_topic == "controller/status":
                out.lines_seq = out.wrench_seq = out.vehicle_seq = out.arm_seq = 0
                out.reference_seq = 0
            log(out_topic, out, at + 100_000)

    ref = _reference()
    inp("controller/reference", ref, t0)
    veh = _vehicle()
    inp("vehicle/state", veh, t0)
    ok = safety_pb2.SafetyState(level=0)  # the supervisor's OK: the controller holds without it
    inp("safety/state", ok, t0)
    for topic, m in (("safety/state", ok), ("controller/reference", ref), ("vehicle/state", veh)):
        log(topic, m, t0)
        run(topic, m, t0)
    never_run = 0
    for ms in range(60, 1200):
        t = t0 + ms * MS
        batch = []
        if ms % 20 == 0:  # held, newest only: a constant pose at 50 Hz
            v = vehicle_pb2.VehicleState()
            v.CopyFrom(veh)
            if late_vehicle and ms >= TURN_MS:
                v.pose.orientation.z, v.pose.orientation.w = math.sin(0.15), math.cos(0.15)
            inp("vehicle/state", v, t)
            late = late_vehicle and ms == TURN_MS
            log("vehicle/state", v, t + (300_000 if late else 50_000))
            run("vehicle/state", v, t + 50_000)
        if ms % 5 == 0:
            w = _wrench(ms)
            inp("force/wrench", w, t)
            batch.append(("force/wrench", w))
        if ms % 33 == 0:
            lf = _lines(ms)
            inp("vision/lines", lf, t)
            batch.append(("vision/lines", lf))
        # same stamp: the wrench arrived first and stepped, the lines came 10 us later
        for k, (topic, m) in enumerate(batch):
            log(topic, m, t + 200_000 + k * 10_000)
            if topic == "vision/lines" and ms == REPLACED_MS:
                never_run += 1  # the next image replaced it in the receive ring
                continue
            run(topic, m, t + 200_000 + k * 10_000)
        if safety and ms in (HOLD_MS, OK_MS):  # after this millisecond's sensor samples
            sf = safety_pb2.SafetyState(level=1 if ms == HOLD_MS else 0)
            inp("safety/state", sf, t + 300_000)
            log("safety/state", sf, t + 400_000)
            run("safety/state", sf, t + 400_000)
    rec.close()
    return never_run


def test_resim_leaves_out_a_replaced_trigger_and_feeds_a_no_op_one(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    assert _live_log(path) == 1
    rep = resim(path, load_target("controller", SETS))
    assert rep.ok, rep.format()
    for t in rep.topics.values():
        assert t.matched == t.logged > 0, t
        assert all(f.max_abs <= 1e-12 for f in t.fields.values()), rep.format()


def test_without_the_held_seqs_the_replaced_trigger_cannot_be_told_apart(tmp_path: Path) -> None:
    """The same log with lines_seq / wrench_seq left out (a log of before 2026-12-15): resim
    takes the replaced lines message for a no-op and the steps after it differ."""
    path = tmp_path / "old.mcap"
    _live_log(path, strip_provenance=True)
    rep = resim(path, load_target("controller", SETS))
    assert not rep.ok
    fields = rep.topics["controller/status"].fields
    bad = [f for name, f in fields.items() if f.out_of_tolerance and not name.endswith("_seq")]
    assert bad, rep.format()  # e_s, q_dot_des, ... after the replaced image
    logged = rep.topics["controller/status"].logged
    assert 0.3 * logged < min(f.first_index for f in bad) < 0.5 * logged  # from ~495 ms on


def test_resim_feeds_the_supervisors_ok_that_took_no_step(tmp_path: Path) -> None:
    """HOLD takes a step (a status names it); the OK after the reset takes none and only
    clears the core's safety level: resim must still feed it, by receive time, or every step
    after it stays safe."""
    path = tmp_path / "safety.mcap"
    _live_log(path, safety=True)
    from services.runtime.logfile import LogFile

    lf = LogFile(path)
    modes = [(lf.decode(m).header.stamp_ns // MS - 10_000, lf.decode(m).mode)
             for m in lf.ordered(topics=["controller/status"])]
    assert {m for t, m in modes if HOLD_MS < t < OK_MS} == {"safe"}
    assert {m for t, m in modes if t > OK_MS + 10} & {"contact", "approach", "free_flight"}
    rep = resim(path, load_target("controller", SETS))
    assert rep.ok, rep.format()
    for t in rep.topics.values():
        assert t.matched == t.logged > 0, t
        assert all(f.max_abs <= 1e-12 for f in t.fields.values()), rep.format()


@pytest.mark.parametrize("named", [True, False])
def test_resim_places_a_held_state_where_the_step_says_it_was_held(
        tmp_path: Path, named: bool) -> None:
    """The service took the turning vehicle state before the wrench of the same millisecond,
    the recorder logged it after: by receive time resim gives that wrench's step the old yaw
    (the world velocity differs); the status's vehicle_seq puts the state before it."""
    path = tmp_path / "late.mcap"
    _live_log(path, strip_provenance=not named, late_vehicle=True)
    rep = resim(path, load_target("controller", SETS))
    if named:
        assert rep.ok, rep.format()
        assert all(f.max_abs <= 1e-12 for t in rep.topics.values() for f in t.fields.values())
    else:
        bad = [f for name, f in rep.topics["vehicle/cmd"].fields.items() if f.out_of_tolerance]
        assert bad, rep.format()
