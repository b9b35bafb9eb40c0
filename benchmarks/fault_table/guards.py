"""Issue 17's input guards (``--only guards``): handler exceptions, a replay onto a live bus,
a stuck F/T value."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.fault_table.common import hil_force_stack, recorder_losses, recover
from schemas import force_pb2
from tests.safety.faultstack import FaultStack, http_get, measure

RELAY = Path(__file__).resolve().parents[2] / "tests" / "runtime" / "relay_service.py"
STUCK_SAMPLES, FT_HZ = 20, 1000  # the supervisor's default exact-hold count; the HIL F/T rate


def _command_log(path: Path, n: int = 500) -> Path:
    """A log of ``n`` moving vehicle/cmd and arm/cmd at 1 kHz, stamped 5 s after the epoch."""
    from schemas import arm_pb2, vehicle_pb2
    from services.recorder.writer import McapFileSink, Recorder

    rec = Recorder(McapFileSink(path))
    for i in range(n):
        t = 5_000_000_000 + i * 1_000_000
        v = vehicle_pb2.VehicleCommand(frame=vehicle_pb2.VehicleCommand.WORLD)
        v.header.stamp_ns, v.header.seq = t, i + 1
        v.velocity.y = 0.2  # towards the wall
        a = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE, values=[0.5] * 6)
        a.header.stamp_ns, a.header.seq = t, i + 1
        for topic, m in (("vehicle/cmd", v), ("arm/cmd", a)):
            rec.offer(f"tdacm/acm1/{topic}", topic, m.DESCRIPTOR.full_name,
                      m.SerializeToString(), t, i + 1)
    rec.close()
    return path


def _in_contact(stack: FaultStack) -> list[list[str]]:
    """The loop 1 s in contact (10 tries); the reasons of the trips on the way."""
    ok, trips = stack.in_contact(budget_s=float("inf"), tries=10, contact_timeout_s=30)
    if not ok:
        raise RuntimeError(f"never 1 s in contact without a trip: {trips}")
    return trips


def _handler_exceptions(stack: FaultStack, bus: Any, health: Any) -> dict[str, Any]:
    """A handler that raises on every sample: 20 bad samples at 200 Hz to the relay, in
    contact. The row, with the lag (ms) from the relay's fault health to the trip."""
    trips = _in_contact(stack)
    bad = force_pb2.WrenchStamped()
    bad.wrench.linear.x = -1.0  # the relay's handler raises on it
    t = time.monotonic()
    for _ in range(20):
        bad.header.stamp_ns = time.time_ns()
        bus.publish("test/in", bad)
        time.sleep(0.005)
    o = measure(stack, "handler_exceptions", t, expect="handler_errors_repeated")
    row = o.as_dict()
    t_thr = None  # the relay's health with the fault: sent at once when the threshold is hit
    while not health.empty():
        h = health.get()
        if any(f.name == "handler_errors_repeated" and f.active for f in h.faults):
            t_thr = h.header.stamp_ns
            break
    row["fault_health_stamp_to_trip_ms"] = None
    if t_thr is not None:
        trip = [m for _, m in stack.log.get("safety/state", t) if m.latched][:1]
        if trip:
            row["fault_health_stamp_to_trip_ms"] = round(
                (trip[0].header.stamp_ns - t_thr) * 1e-6, 1)
            if o.safe_cmd_ms is not None and o.detect_ms is not None:
                # the threshold is crossed when the relay stamps that health (wall clock,
                # as the supervisor's stamps); the safe command follows the trip by
                # safe_cmd - detect on the observer's clock
                row["after_threshold_ms"] = round(row["fault_health_stamp_to_trip_ms"]
                                                  + o.safe_cmd_ms - o.detect_ms, 1)
    row["unrelated_trips_before"] = trips
    row["data_lost"] = recorder_losses(stack, t, time.monotonic())
    return row


def _replay(stack: FaultStack, bus: Any, out_dir: Path) -> dict[str, Any]:
    """A replay of moving commands onto the live stack in contact (refused), then the same
    with --force (the sim's newer-only inputs refuse the stale stamps)."""
    import subprocess

    from schemas import runtime_pb2
    from tests.support.procs import tdacm_argv

    log = _command_log(out_dir / "commands.mcap")
    trips = _in_contact(stack)
    t = time.monotonic()
    r = subprocess.run(tdacm_argv("replay", str(log), "--connect", stack.endpoint),
                       capture_output=True, text=True, timeout=120)
    refused_s = time.monotonic() - t
    time.sleep(1.0)
    replayed = [m for _, m in stack.log.get("vehicle/cmd", t) if m.header.stamp_ns < 10**10]
    latched = [list(m.reasons) for _, m in stack.log.get("safety/state", t) if m.latched]
    forces = [m.normal_force for _, m in stack.log.get("sim/truth", t)]
    sim_h = bus.wait_for("health/sim", runtime_pb2.Health, timeout=10)
    before = dict(sim_h.counters)
    refused_before = {k: v for k, v in before.items()
                      if k.startswith(("not_newer", "newer_only"))}
    t_f = time.monotonic()
    rf = subprocess.run(tdacm_argv("replay", str(log), "--connect", stack.endpoint,
                                   "--force"), capture_output=True, text=True, timeout=120)
    time.sleep(1.5)
    sim_h = bus.wait_for("health/sim", runtime_pb2.Health, timeout=10)
    after = dict(sim_h.counters)
    forced_forces = [m.normal_force for _, m in stack.log.get("sim/truth", t_f)]
    return {"fault": "replay_onto_live_bus", "exit_status": r.returncode,
            "refused_after_ms": round(refused_s * 1e3), "refusal": r.stderr.strip()[-400:],
            "replayed_commands_on_bus": len(replayed), "tripped": bool(latched),
            "reasons": latched[0] if latched else [],
            "peak_force_N": round(max(forces, default=0.0), 2),
            "unrelated_trips_before": trips,
            "data_lost": recorder_losses(stack, t, time.monotonic()),
            "forced": {"exit_status": rf.returncode,
                       "refused_by_the_sim_not_newer": {
                           k: after.get(k, 0) - before.get(k, 0) for k in after
                           if k.startswith(("not_newer", "newer_only"))},
                       "peak_force_N": round(max(forced_forces, default=0.0), 2)},
            "sim_refusals_before_the_replay": refused_before}


def _stuck_ft() -> dict[str, Any]:
    """A stuck F/T value on the HIL stack: the row of its trip."""
    stack, http = hil_force_stack()
    try:
        t = time.monotonic()
        http_get(http, "/tdacm/fault?stuck=1")
        o = measure(stack, "stuck_ft_value", t, stale_topic="force/wrench",
                    threshold_s=STUCK_SAMPLES / FT_HZ, check_resume=False,
                    expect="stuck force/wrench")
        row = o.as_dict()
        row["note"] = ("after_threshold: the trip minus (the last wrench before the fault + "
                       f"{STUCK_SAMPLES} samples at {FT_HZ} Hz); no controller here: the "
                       "safety/state is the safe command")
        print(json.dumps(row), file=sys.stderr, flush=True)
        http_get(http, "/tdacm/fault?stuck=0")
    finally:
        stack.close()
    return row


def guard_faults(out_dir: Path) -> list[dict[str, Any]]:
    """Issue 17's input-guard rows: handler exceptions and a replay attempt on the sim stack in
    contact, a stuck F/T value on the HIL stack."""
    from schemas import runtime_pb2
    from tests.support.procs import Proc

    rows: list[dict[str, Any]] = []
    stack = FaultStack("sim-safety.yaml", {"TDACM_REC_OUT": str(out_dir / "guards_{utc}.mcap"),
                                           "TDACM_SCENARIO": "hold"})
    relay = None
    try:
        bus = stack.connect()
        stack.wait_ok(300)
        relay = Proc([sys.executable, str(RELAY), "--set",
                      f"zenoh.connect=['{stack.endpoint}']", "--set", "health_period_s=1.0"])
        health = bus.subscribe("health/relay", runtime_pb2.Health)
        bus.wait_for("health/relay", runtime_pb2.Health, timeout=60)
        recover(stack)
        rows.append(_handler_exceptions(stack, bus, health))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        # the fault clears 1 s after the last exception; the supervisor keeps a fault of a
        # service that is gone, so the relay stops only once its health says so
        bus.wait_for("health/relay", runtime_pb2.Health, lambda h: not any(
            f.name == "handler_errors_repeated" and f.active for f in h.faults), timeout=30)
        recover(stack)
        relay.stop()
        relay = None
        rows.append(_replay(stack, bus, out_dir))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    finally:
        if relay is not None:
            relay.stop()
        stack.close()
    rows.append(_stuck_ft())
    return rows
