"""The sim stack's faults (issue 8) and the HIL force stack's (``--only sim``, ``--only hil``)."""

from __future__ import annotations

import itertools
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import psutil

from benchmarks.fault_table.common import (
    LINES_S,
    WRENCH_S,
    bad_wrench,
    hil_force_stack,
    recorder_losses,
    recover,
)
from tests.safety.faultstack import FaultStack, http_get, measure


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

        def run(name: str, inject: Any, **kw: Any) -> None:
            ok, trips = stack.in_contact(budget_s=180)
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


def hil_faults() -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    stack, http = hil_force_stack()
    try:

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
