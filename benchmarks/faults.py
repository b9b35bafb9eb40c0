"""Fault-injection table on the real distributed stacks (JSON): issue 8's "what it must show".

Two stacks under ``tdacm up`` (tests/safety/stacks/), with the supervisor at the issue's default
thresholds (lines 200 ms, wrench 20 ms, vehicle state 100 ms):

- ``sim-safety.yaml`` (sim, reference, vision, controller, recorder, safety), with the arm
  pushing on the wall at 2.5 N (the reference's ``hold`` scenario) when each fault comes, so
  every trip must RETREAT off the wall, then HOLD: NaN in a wrench,
  a clock jump (wrench stamps of a device whose clock stepped +10 s), a frozen camera stream
  (vision SIGSTOPped for 1.5 s: its token stays, its lines stop), SIGKILL of vision, SIGKILL of
  the controller (the supervisor's takeover holds), and a full disk for the recorder
  (RLIMIT_FSIZE at its current file size: EFBIG, it fails and is restarted).
- ``sim-safety.yaml`` again, for the supervisor itself (issue 17, fail closed): SIGKILL of the
  supervisor with the arm pushing at 2.5 N. Nothing trips (the supervisor is gone); every
  actuator holds once its last ``safety/state`` is older than the deadline (3 supervisor
  periods, 0.3 s), ``tdacm up`` restarts the supervisor latched (``supervisor_restarted``), and
  the loop resumes only after the operator's reset. Columns: the safe command's lag after the
  deadline (from the last ``safety/state`` the observer saw), the peak force, whether anything
  moved before the reset, data lost.
- ``hil-force-safety.yaml`` (sim -> ATI emulator -> RDT -> the real force service): 30% packet
  loss on the RDT link for 5 s, a frozen F/T (the emulator repeats one reading: the force
  service's ``frozen_stream`` fault), SIGKILL of the force service.

Per fault: detection latency (first latched ``safety/state``), time to the safe command (first
``vehicle/cmd`` hold or retreat; ``arm/cmd`` HOLD separately), the safe command's lag after the
staleness threshold (goal <= 50 ms), the peak contact force (``sim/truth.normal_force``; limit
15 N), the force at the fault, when the retreat had the probe off the wall and how the retreat
ended, whether the loop stayed stopped until the operator's reset, and data lost (recorder).
Between faults the operator resets (retried until accepted). Baseline: the time the supervisor
takes to publish OK after a reset, measured in the same run.

Issue 17's input guards (``guard_faults``, ``--only guards``): a service whose handler raises on
every sample (tests/runtime/relay_service.py beside the sim stack, in contact), a replay of
moving commands onto the live sim stack (refused; then with ``--force``, where the sim's
newer-only command inputs refuse the stale stamps), a stuck F/T value on the HIL stack.

Further parts (issue 17):
- ``supervisor``: the supervisor SIGKILLed in contact (fail closed, restart, reset);
- ``mavlink``: unsigned and wrongly signed MAVLink commands against the signed vehicle-autopilot
  link (benchmarks/mavlink_signing.py);
- ``secure``: the split deploy secured end to end (benchmarks/secure_faults.py): a forged
  ``safety/state`` OK from non-supervisor identities, and a ground partition;
- ``guards``: the input guards (``guard_faults`` below).

    python benchmarks/faults.py [--only PART] > faults.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import re
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import itertools

from schemas import force_pb2
from tdacm.safety import SAFETY_DEADLINE_S
from tests.safety.faultstack import FaultStack, http_get, measure, measure_supervisor_kill
from tests.support.procs import free_port

LINES_S, WRENCH_S, VEHICLE_S = 0.2, 0.02, 0.1


def warm() -> None:
    """Compile the numba kernels once before any process needs them (cached on disk)."""
    import numpy as np

    from tdacm.model import CoupledSystem, Inputs, SimParams

    s = CoupledSystem(SimParams.preset("seed"))
    st = s.step(s.initial_state(), Inputs(arm_values=np.full(4, 1.0)))
    s.observe(st)
    s.camera_jacobian(st)


def recover(stack: FaultStack, timeout_s: float = 120.0) -> float:
    """Operator resets until the supervisor says OK; returns reset -> OK (s) of the last try."""
    t, t_ok = stack.recover(timeout_s, per_try_s=1.5, source="benchmark")
    return t_ok - t


def recorder_losses(stack: FaultStack, t0: float, t1: float) -> dict[str, Any]:
    hs = [(t, m) for t, m in stack.log.get("health/recorder", t0 - 2.0) if t <= t1 + 2.0]
    if len(hs) < 2:
        return {"recorder_health_msgs": len(hs)}

    def lost(m: Any) -> int:
        return sum(int(x.drops + x.seq_gaps) for x in m.topics)

    restarts = sum(1 for (_, a), (_, b) in itertools.pairwise(hs) if b.uptime_s < a.uptime_s)
    gap = max((b[0] - a[0] for a, b in itertools.pairwise(hs)), default=0.0)
    return {"drops_and_gaps": max(0, lost(hs[-1][1]) - lost(hs[0][1])) if not restarts else None,
            "recorder_restarts": restarts, "longest_health_gap_s": round(gap, 2)}


def bad_wrench(stamp_ns: int, nan: bool) -> force_pb2.WrenchStamped:
    w = force_pb2.WrenchStamped()
    w.header.stamp_ns, w.header.frame_id = stamp_ns, "ft"
    if nan:
        w.wrench.linear.x = float("nan")
    return w


def sim_faults(out_dir: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    stack = FaultStack("sim-safety.yaml", {"TDACM_REC_OUT": str(out_dir / "faults_{utc}.mcap"),
                                           "TDACM_SCENARIO": "hold"})
    try:
        bus = stack.connect()
        stack.wait_ok(300)
        base = recover(stack)
        t_q = time.monotonic()
        time.sleep(10.0)
        quiet = [list(m.reasons) for _, m in stack.log.get("safety/state", t_q) if m.latched]
        rows.append({"fault": "none_10s_quiet_window", "tripped": bool(quiet),
                     "reasons": quiet[0] if quiet else []})
        if quiet:
            recover(stack)

        def pushing() -> tuple[bool, list[list[str]]]:
            """Until the supervisor is OK and the probe has pushed for 1 s (True), or 180 s
            (False); with the reasons of any trip on the way (not caused by a fault: a loaded
            box), each reset."""
            trips: list[list[str]] = []
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                tripped = stack.latched_state()
                if tripped is not None:
                    trips.append(list(tripped.reasons))
                    recover(stack)
                try:
                    stack.wait_contact(min_force_N=1.0, hold_s=1.0, timeout_s=20)
                except TimeoutError:
                    continue
                if stack.log.get("safety/state") and stack.latched_state() is None:
                    return True, trips
            return False, trips

        def run(name: str, inject: Any, **kw: Any) -> None:
            ok, trips = pushing()
            if not ok:  # a row that says so, and on to the next fault
                rows.append({"fault": name, "measured": False,
                             "why": "never 1 s in contact without a trip within 180 s",
                             "unrelated_trips_before": trips})
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
                return
            t = time.monotonic()
            inject()
            o = measure(stack, name, t, **kw)
            row = o.as_dict()
            row["unrelated_trips_before"] = trips
            row["data_lost"] = recorder_losses(stack, t, time.monotonic())
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
            time.sleep(kw.get("settle", 0.0))

        run("nan_wrench", lambda: bus.publish("force/wrench", bad_wrench(time.time_ns(), True)),
            expect="invalid force/wrench")
        recover(stack)
        run("clock_jump_+10s", lambda: bus.publish("force/wrench",
                                                   bad_wrench(time.time_ns() + 10**10, False)),
            expect="clock jump")
        recover(stack)
        vision = stack.pid_of("vision")
        run("frozen_camera_stream", lambda: os.kill(vision, signal.SIGSTOP),
            stale_topic="vision/lines", threshold_s=LINES_S, expect="vision/lines")
        time.sleep(1.0)
        os.kill(vision, signal.SIGCONT)
        recover(stack)
        run("sigkill_vision", lambda: os.kill(stack.pid_of("vision"), signal.SIGKILL),
            stale_topic="vision/lines", threshold_s=LINES_S, expect="vision")
        recover(stack)

        def full_disk() -> None:
            rec = psutil.Process(stack.pid_of("recorder"))
            files = [f.path for f in rec.open_files() if f.path.endswith(".mcap")]
            size = os.path.getsize(files[0]) if files else 0
            rec.rlimit(psutil.RLIMIT_FSIZE, (size + 1, size + 1))

        run("recorder_full_disk", full_disk, expect="service recorder lost")
        recover(stack)
        # last: the launcher does not restart a controller that died in contact (it reads
        # controller/status), so the stack cannot be reset after this one
        run("sigkill_controller", lambda: os.kill(stack.pid_of("controller"), signal.SIGKILL),
            expect="service controller lost")
        rows.append({"fault": "baseline_reset_to_ok", "ms": round(base * 1e3, 1)})
    finally:
        rc = stack.close()
        rows.append({"fault": "sim_stack_exit", "launcher_rc": rc})
    return rows


# a SafetyGate's hold, as tdacm up prefixes its log: "sim  | 2026-12-22 03:48:49,258 WARNING
# [sim] tdacm.sim: HOLD: safety/state stale: 301 ms > 300 ms (deadline 300 ms)"
_GATE_STALE = re.compile(r"^(\S+)\s*\|.*? HOLD: safety/state stale: (\d+) ms > ", re.M)


def gate_ages(log: str) -> dict[str, int]:
    """Per service, the age (ms, its own monotonic clock from its receipt of the last state) at
    which its gate first held: the deadline plus the gate's own lag."""
    ages: dict[str, int] = {}
    for name, age in _GATE_STALE.findall(log):
        ages.setdefault(name, int(age))
    return ages


def supervisor_faults(out_dir: Path) -> list[dict[str, Any]]:
    """SIGKILL of the supervisor in contact (module doc), on a stack of its own."""
    rows: list[dict[str, Any]] = []
    stack = FaultStack("sim-safety.yaml", {"TDACM_REC_OUT": str(out_dir / "sup_{utc}.mcap"),
                                           "TDACM_SCENARIO": "hold"})
    try:
        stack.connect()
        stack.wait_ok(300)
        recover(stack)
        trips: list[list[str]] = []  # unrelated trips on the way (a loaded box), each reset
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            tripped = stack.latched_state()
            if tripped is not None:
                trips.append(list(tripped.reasons))
                recover(stack)
            try:
                stack.wait_contact(min_force_N=1.0, hold_s=1.0, timeout_s=20)
            except TimeoutError:
                continue
            if stack.latched_state() is None:
                break
        seen = len(stack.launcher.output())
        pid = stack.pid_of("safety")  # (psutil walks every child: tens of ms on a loaded box)
        t = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        k = measure_supervisor_kill(stack, t, SAFETY_DEADLINE_S)
        gates = gate_ages(stack.launcher.output()[seen:])
        t_reset, t_ok = stack.recover(120, per_try_s=1.5, source="benchmark")
        with contextlib.suppress(TimeoutError):  # the loop closes on the wall again
            stack.wait_contact(min_force_N=1.0, hold_s=0.5, timeout_s=60)
        moving = [tt for tt, m in stack.log.get("vehicle/cmd", t + (k.safe_cmd_ms or 0) * 1e-3)
                  if not m.hold]
        row = k.as_dict()
        row.update({"deadline_ms": round(SAFETY_DEADLINE_S * 1e3, 1),
                    "resumed_only_after_reset": bool(moving) and min(moving) > t_reset,
                    "reset_to_ok_ms": round((t_ok - t_reset) * 1e3, 1),
                    "resumed_after_reset_ms": (round((moving[0] - t_reset) * 1e3, 1)
                                               if moving else None),
                    "unrelated_trips_before": trips,
                    "gate_age_at_hold_ms": gates,
                    "data_lost": recorder_losses(stack, t, time.monotonic())})
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    finally:
        rc = stack.close()
        rows.append({"fault": "supervisor_stack_exit", "launcher_rc": rc})
    return rows


def hil_faults() -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    http = free_port()
    env = {"TDACM_RDT_PORT": str(free_port()), "TDACM_RDT_TCP_PORT": str(free_port()),
           "TDACM_FT_HTTP_PORT": str(http)}
    stack = FaultStack("hil-force-safety.yaml", env)
    try:
        stack.connect()
        stack.wait_ok(300)
        time.sleep(2.0)
        recover(stack)  # the sim's start transient on the F/T may have tripped already

        t = time.monotonic()
        http_get(http, "/tdacm/fault?drop=0.3")
        time.sleep(5.0)
        http_get(http, "/tdacm/fault?drop=0")
        ws = [tt for tt, _ in stack.log.get("force/wrench", t) if tt <= t + 5.0]
        gaps = [b - a for a, b in itertools.pairwise(ws)]
        trips = [m for _, m in stack.log.get("safety/state", t) if m.latched]
        rows.append({"fault": "rdt_packet_loss_30pct_5s", "wrench_rate_hz": round(len(ws) / 5, 1),
                     "max_gap_ms": round(max(gaps, default=0) * 1e3, 1),
                     "tripped": bool(trips), "reasons": list(trips[0].reasons) if trips else []})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        if trips:
            recover(stack)

        t = time.monotonic()
        http_get(http, "/tdacm/fault?freeze=1")
        rows.append(measure(stack, "frozen_ft_sensor", t, check_resume=False,
                            expect="frozen_stream").as_dict())
        http_get(http, "/tdacm/fault?clear=1")
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        time.sleep(1.0)
        recover(stack)

        t = time.monotonic()
        os.kill(stack.pid_of("force"), signal.SIGKILL)
        rows.append(measure(stack, "sigkill_force", t, stale_topic="force/wrench",
                            threshold_s=WRENCH_S, check_resume=False,
                            expect="force").as_dict())
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    finally:
        stack.close()
    return rows


RELAY = Path(__file__).resolve().parents[1] / "tests" / "runtime" / "relay_service.py"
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


def guard_faults(out_dir: Path) -> list[dict[str, Any]]:
    """Issue 17's input-guard rows: handler exceptions and a replay attempt on the sim stack in
    contact, a stuck F/T value on the HIL stack."""
    import subprocess

    from schemas import runtime_pb2
    from tests.support.procs import Proc, tdacm_argv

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

        def in_contact() -> list[list[str]]:
            trips: list[list[str]] = []
            for _ in range(10):
                tripped = stack.latched_state()
                if tripped is not None:
                    trips.append(list(tripped.reasons))
                    recover(stack)
                try:
                    stack.wait_contact(min_force_N=1.0, hold_s=1.0, timeout_s=30)
                except TimeoutError:
                    continue
                if stack.latched_state() is None:
                    return trips
            raise RuntimeError(f"never 1 s in contact without a trip: {trips}")

        # -- a handler that raises on every sample: 20 bad samples at 200 Hz
        trips = in_contact()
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
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
        # the fault clears 1 s after the last exception; the supervisor keeps a fault of a
        # service that is gone, so the relay stops only once its health says so
        bus.wait_for("health/relay", runtime_pb2.Health, lambda h: not any(
            f.name == "handler_errors_repeated" and f.active for f in h.faults), timeout=30)
        recover(stack)
        relay.stop()
        relay = None

        # -- a replay of moving commands onto the live stack, then the same with --force
        log = _command_log(out_dir / "commands.mcap")
        trips = in_contact()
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
        row = {"fault": "replay_onto_live_bus", "exit_status": r.returncode,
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
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    finally:
        if relay is not None:
            relay.stop()
        stack.close()

    http = free_port()
    env = {"TDACM_RDT_PORT": str(free_port()), "TDACM_RDT_TCP_PORT": str(free_port()),
           "TDACM_FT_HTTP_PORT": str(http)}
    stack = FaultStack("hil-force-safety.yaml", env)
    try:
        stack.connect()
        stack.wait_ok(300)
        time.sleep(2.0)
        recover(stack)
        t = time.monotonic()
        http_get(http, "/tdacm/fault?stuck=1")
        o = measure(stack, "stuck_ft_value", t, stale_topic="force/wrench",
                    threshold_s=STUCK_SAMPLES / FT_HZ, check_resume=False,
                    expect="stuck force/wrench")
        row = o.as_dict()
        row["note"] = ("after_threshold: the trip minus (the last wrench before the fault + "
                       f"{STUCK_SAMPLES} samples at {FT_HZ} Hz); no controller here: the "
                       "safety/state is the safe command")
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
        http_get(http, "/tdacm/fault?stuck=0")
    finally:
        stack.close()
    return rows


def mavlink_faults() -> list[dict[str, Any]]:
    """The "unsigned MAVLink command" rows: attack commands sent, obeyed (goal 0), refused and
    counted by the autopilot, and the service's own messages lost (goal 0)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import mavlink_signing

    return mavlink_signing.run()
def tendons_faults() -> list[dict[str, Any]]:
    """Issue 17: the tendons service SIGKILLed in contact, stopped by the ODrives' watchdog
    (benchmarks/tendons_watchdog.py: emulator + service + CAN sniffer, not under tdacm up)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import tendons_watchdog

    return tendons_watchdog.rows(runs=3)


def buckling_faults() -> list[dict[str, Any]]:
    """Issue 16 item 5 on the distributed stack: deploy/sim.yaml on the full dynamics
    (``TDACM_SIM_DYNAMICS=full``, seed_probe chain limit 1.085 N) with the paper's 2.5 N Test 1
    reference. The buckling guard must latch before the push; the row gives the trip's delay
    after the supervisor's first safety/state and the largest wall force (sim/truth) seen."""
    root = Path(__file__).resolve().parents[1]
    stack = FaultStack(str(root / "deploy" / "sim.yaml"),
                       {"TDACM_SIM_DYNAMICS": "full", "TDACM_REC_DIR": tempfile.mkdtemp()},
                       watch=("safety/state", "sim/truth"))
    try:
        stack.connect()
        t0, _ = stack.wait_state(lambda m: True, 0.0, 300)
        t_trip, m = stack.wait_state(lambda m: m.latched, 0.0, 300)
        time.sleep(10.0)  # the sim runs on: nothing may push while latched
        f = [x.normal_force for _, x in stack.log.get("sim/truth")]
        states = [x for _, x in stack.log.get("safety/state", t_trip)]
        return [{"fault": "buckling_reference_2.5N_full_dynamics",
                 "reasons": list(m.reasons),
                 "tripped_on_buckling": any(r.startswith("buckling") for r in m.reasons),
                 "trip_after_first_state_ms": round((t_trip - t0) * 1e3, 1),
                 "stayed_latched_10s": all(x.latched for x in states),
                 "peak_wall_force_N": round(max(f, default=0.0), 3), "sim_truth_samples": len(f)}]
    finally:
        stack.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["sim", "supervisor", "hil", "guards", "mavlink", "secure",
                                         "buckling"])
    args = ap.parse_args(argv)
    warm()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="tdacm-faults-") as d:
        if args.only in (None, "sim"):
            rows += sim_faults(Path(d))
        if args.only in (None, "supervisor"):
            rows += supervisor_faults(Path(d))
        if args.only in (None, "hil"):
            rows += hil_faults()
        if args.only in (None, "guards"):
            rows += guard_faults(Path(d))
        if args.only in (None, "mavlink"):
            rows += mavlink_faults()
        if args.only in (None, "secure"):  # issue 17: forged OK, ground partition (split deploy)
            from benchmarks.secure_faults import secure_faults
            rows += secure_faults(Path(d))
        if args.only in (None, "tendons"):
            rows += tendons_faults()
        if args.only in (None, "buckling"):  # issue 16 item 5: the full dynamics at 2.5 N
            rows += buckling_faults()
    print(json.dumps({"benchmark": "faults",
                      "note": "safe_cmd: first vehicle/cmd hold or retreat after the trip; the "
                              "HIL stack has no controller, there the safety/state is the safe "
                              "command (the vehicle service holds on it) and after_threshold "
                              "is measured to the trip", "host": platform.node(), "cpus": os.cpu_count(),
                      "load_1min": round(os.getloadavg()[0], 2),
                      "thresholds_ms": {"lines": 200, "wrench": 20, "vehicle_state": 100},
                      "goal_after_threshold_ms": 50, "force_limit_N": 15.0, "faults": rows},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
