"""The supervisor SIGKILLed in contact (issue 17, fail closed; ``--only supervisor``)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.fault_table.common import recorder_losses, recover
from tdacm.safety import SAFETY_DEADLINE_S
from tests.safety.faultstack import FaultStack, measure_supervisor_kill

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
        _, trips = stack.in_contact(budget_s=240)  # (on regardless, as it always did)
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
