"""Issue 17's security rows of the fault table, on the split deploy secured end to end (JSON).

tests/security/stacks/split-aircraft.yaml and split-ground.yaml under two ``tdacm up``, the
routers linked over mutual TLS through a relay (tests/support/secure.py), both enforcing the
shipped ACLs, the arm pushing on the wall at 2.5 N (the reference's ``hold``) before each fault:

- ``forged_ok_from_non_supervisor_identity``: the operator's e-stop trips the supervisor; then
  sessions with the controller's, the sim's and the operator's certificates publish
  ``safety/state`` OK at 100 Hz for 2 s. Counted at an onboard reader (the vehicle's identity):
  forged samples delivered (goal 0), whether a non-hold ``vehicle/cmd`` or a controller step
  out of safe mode came before the operator's reset (goal no), and the peak force meanwhile.
- ``ground_partition``: the relay drops every byte of the router-to-router link (nothing is
  closed). Detection (the first latched ``safety/state``) after the cut and after the threshold
  (the last ground heartbeat seen onboard + ``operator_timeout_s``; goal <= 50 ms), the first
  ``vehicle/cmd`` hold, the level (HOLD in contact), when RETREAT came (``partition_grace_s``
  later), the peak contact force and when the probe was off the wall (``sim/truth``).

Data lost, per fault: the onboard recorder's (``recorder_aircraft``, deploy/aircraft.yaml's)
health counters from just before the fault to just after the row: ``dropped``,
``transport_gaps``, ``unrecovered``; and at the end the sequence numbers the recording lacks,
per topic, read back from its file (``whole_run_onboard_recording``).

    python benchmarks/secure_faults.py > secure_faults.json   (or benchmarks/faults.py --only secure)
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from schemas import controller_pb2, runtime_pb2, safety_pb2, sim_pb2, vehicle_pb2
from services.recorder.logtools import log_info
from services.runtime.bus import Publisher, decode, key, open_session
from services.runtime.settings import ZenohSettings
from tests.support.procs import REPO, tdacm_argv
from tests.support.secure import Relay, SplitStack

L = safety_pb2.SafetyState
TIMEOUT_S, GRACE_S = 0.5, 2.0  # split-aircraft.yaml's operator_timeout_s; the grace set here


class Log:
    """(receipt monotonic s, message) per topic, from a session of one identity."""

    def __init__(self, endpoint: str, certs: Path, identity: str) -> None:
        self.session = open_session(ZenohSettings(mode="client", connect=[endpoint],
                                                  tls_dir=certs, identity=identity))
        self.rows: dict[str, list[tuple[float, Any]]] = {}
        self.lock = threading.Lock()
        self.subs: list[Any] = []

    def track(self, topic: str, msg_type: Any) -> None:
        rows = self.rows.setdefault(topic, [])

        def on(sample: Any) -> None:
            t = time.monotonic()
            try:
                m = decode(msg_type, sample.payload.to_bytes(), str(sample.encoding))
            except Exception:
                return
            with self.lock:
                rows.append((t, m))
        self.subs.append(self.session.declare_subscriber(key("acm1", topic), on))

    def get(self, topic: str, since: float = 0.0) -> list[tuple[float, Any]]:
        with self.lock:
            return [r for r in self.rows.get(topic, []) if r[0] >= since]

    def first(self, topic: str, since: float, pred: Any, timeout_s: float) -> tuple[float, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for r in self.get(topic, since):
                if pred(r[1]):
                    return r
            time.sleep(0.01)
        raise TimeoutError(f"nothing on {topic} matched within {timeout_s} s")


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(tdacm_argv(*args), capture_output=True, text=True, timeout=60, cwd=REPO)


def wait_contact(log: Log, hold_s: float = 1.0, timeout_s: float = 120.0) -> None:
    deadline, since = time.monotonic() + timeout_s, None
    t0 = time.monotonic()
    while time.monotonic() < deadline:
        for t, m in log.get("sim/truth", t0):
            since = (since or t) if m.normal_force >= 1.0 else None
            if since is not None and t - since >= hold_s:
                return
        t0 = time.monotonic()
        time.sleep(0.05)
    raise TimeoutError("no contact")


def reset_until_ok(op: list[str], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while "safety/state: OK" not in cli("operator", "reset", *op).stdout:
        if time.monotonic() > deadline:
            raise TimeoutError("the supervisor did not accept a reset")
        time.sleep(1.0)


def peak_force(log: Log, t0: float, t1: float) -> float:
    return round(max((m.normal_force for t, m in log.get("sim/truth", t0) if t <= t1),
                     default=0.0), 2)


def forged_ok(air: Log, certs: Path, air_ep: str, op: list[str]) -> dict[str, Any]:
    t_trip = time.monotonic()
    assert cli("estop", "--reason", "bench", *op).returncode == 0
    air.first("safety/state", t_trip, lambda m: m.latched, 5)
    forgers = []
    for cn in ("controller", "sim", "vision"):
        s = open_session(ZenohSettings(mode="client", connect=[air_ep], tls_dir=certs,
                                       identity=cn))
        forgers.append((s, Publisher(s, "acm1", "safety/state", L)))
    g = open_session(ZenohSettings(mode="client", connect=[op[op.index("--connect") + 1]],
                                   tls_dir=certs, identity="operator"))
    forgers.append((g, Publisher(g, "acm1", "safety/state", L)))
    time.sleep(0.5)
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < 2.0:
        for _, pub in forgers:
            pub.put(L(level=L.OK, reasons=["forged"]))
            sent += 1
        time.sleep(0.01)
    time.sleep(0.5)
    t1 = time.monotonic()
    delivered = sum(1 for _, m in air.get("safety/state", t0) if "forged" in m.reasons)
    moved = [m for t, m in air.get("vehicle/cmd", t0) if t <= t1 and not m.hold]
    stepped = [m for t, m in air.get("controller/status", t0) if t <= t1 and m.mode != "safe"]
    for s, _ in forgers:
        s.close()
    assert cli("estop", "--release", *op).returncode == 0
    return {"fault": "forged_ok_from_non_supervisor_identity",
            "identities": ["controller", "sim", "vision", "operator"], "forged_sent": sent,
            "forged_delivered_onboard": delivered, "moving_vehicle_cmd_before_reset": len(moved),
            "controller_steps_out_of_safe_before_reset": len(stepped),
            "peak_force_N": peak_force(air, t_trip, t1)}


def partition(air: Log, relay: Relay) -> dict[str, Any]:
    f_at = air.get("sim/truth")[-1][1].normal_force
    beats = air.get("operator/heartbeat")
    relay.cut()
    t_cut = time.monotonic()
    last_beat = max(t for t, _ in air.get("operator/heartbeat", beats[-1][0] if beats else 0))
    t_trip, trip = air.first("safety/state", t_cut, lambda m: m.latched, 5)
    t_cmd, _ = air.first("vehicle/cmd", t_cut, lambda m: m.hold, 5)
    t_ret, _ = air.first("safety/state", t_trip, lambda m: m.level == L.RETREAT, GRACE_S + 5)
    time.sleep(1.5)
    off = next((t for t, m in air.get("sim/truth", t_ret) if m.normal_force < 0.5), None)
    held_force = [m.normal_force for t, m in air.get("sim/truth", t_trip) if t < t_ret]
    relay.restore()
    return {"fault": "ground_partition", "force_at_fault_N": round(f_at, 2),
            "detect_ms_after_cut": round((t_trip - t_cut) * 1e3, 1),
            "detect_ms_after_threshold": round((t_trip - last_beat - TIMEOUT_S) * 1e3, 1),
            "safe_cmd_ms_after_cut": round((t_cmd - t_cut) * 1e3, 1),
            "safe_cmd_ms_after_threshold": round((t_cmd - last_beat - TIMEOUT_S) * 1e3, 1),
            "level": L.Level.Name(trip.level), "reason": trip.reasons[0],
            "force_held_N": [round(min(held_force, default=0), 2),
                             round(max(held_force, default=0), 2)],
            "retreat_s_after_trip": round(t_ret - t_trip, 3),
            "off_wall_ms_after_retreat": None if off is None else round((off - t_ret) * 1e3, 1),
            "peak_force_N": peak_force(air, t_cut, time.monotonic())}


REC = "health/recorder_aircraft"
REC_COUNTERS = ("written", "dropped", "transport_gaps", "unrecovered")


def recorder_counters(log: Log) -> dict[str, int]:
    """The onboard recorder's newest loss counters (cumulative; its health at 1 Hz)."""
    last = log.get(REC)[-1:]
    return {k: int(last[0][1].counters[k]) if last and k in last[0][1].counters else 0
            for k in REC_COUNTERS}


def data_lost(log: Log, before: dict[str, int]) -> dict[str, int]:
    """What the onboard recorder lost since ``before`` (its counters then): ``dropped`` (its
    own queue overflowed), ``transport_gaps`` (sequence numbers skipped upstream, per
    publisher: lost before the recorder, or not yet recovered from a caching publisher),
    ``unrecovered`` (of those, the ones no cache held any more); ``written`` for scale. Waits
    for a health message from after the call (the counters are sampled at 1 Hz)."""
    t = time.monotonic()
    with contextlib.suppress(TimeoutError):
        log.first(REC, t + 0.01, lambda m: True, 5)
    now = recorder_counters(log)
    return {k: now[k] - before.get(k, 0) for k in REC_COUNTERS}


def recording_gaps(rec_dir: Path) -> dict[str, Any]:
    """Per topic, the sequence numbers the onboard recording lacks (the whole run, read back
    after the stacks stopped): onboard publishers and the ground's (across the link)."""
    files = sorted(rec_dir.glob("aircraft_*.mcap"))
    if not files:
        return {"files": 0}
    gaps: dict[str, int] = {}
    n = 0
    for f in files:
        info = log_info(f)
        n += info.messages
        for ti in info.topics:
            if ti.transport_seq_missing:
                gaps[ti.topic] = gaps.get(ti.topic, 0) + ti.transport_seq_missing
    return {"files": len(files), "messages": n, "transport_seq_missing_by_topic": gaps}


def secure_faults(work: Path) -> list[dict[str, Any]]:
    stack = SplitStack.start(work, for_s=600, grace_s=GRACE_S,
                             extra_env={"TDACM_REC_DIR": str(work / "rec")})
    certs, relay, air_ep, op = stack.certs, stack.relay, stack.air_ep, stack.op
    rows: list[dict[str, Any]] = []
    log: Log | None = None
    try:
        deadline = time.monotonic() + 60
        while log is None:
            try:
                log = Log(air_ep, certs, "vehicle")  # where the actuators read
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        for topic, t in (("safety/state", L), ("vehicle/cmd", vehicle_pb2.VehicleCommand),
                         ("controller/status", controller_pb2.ControllerStatus),
                         ("sim/truth", sim_pb2.SimTruth),
                         ("operator/heartbeat", safety_pb2.OperatorCommand),
                         (REC, runtime_pb2.Health)):
            log.track(topic, t)
        log.first("safety/state", 0, lambda m: m.level == L.HOLD and not any(
            r.startswith("waiting") for r in m.reasons), 120)
        for fault in ("forged", "partition"):
            reset_until_ok(op)
            wait_contact(log)
            rec0 = recorder_counters(log)
            rows.append(forged_ok(log, certs, air_ep, op) if fault == "forged"
                        else partition(log, relay))
            rows[-1]["data_lost_onboard_recorder"] = data_lost(log, rec0)
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    finally:
        if log is not None:
            log.session.close()
        stack.stop()
    rows.append({"fault": "whole_run_onboard_recording", **recording_gaps(work / "rec")})
    return rows


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="tdacm-secure-faults-") as d:
        rows = secure_faults(Path(d))
    print(json.dumps({"benchmark": "secure_faults", "host": platform.node(),
                      "cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2),
                      "operator_timeout_s": TIMEOUT_S, "partition_grace_s": GRACE_S,
                      "goal_after_threshold_ms": 50, "faults": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
