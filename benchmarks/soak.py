"""Soak run (JSON): the full sim stack at 1 kHz for 10 minutes, memory flat, nothing lost.

Runs tests/safety/stacks/sim-safety.yaml (sim at 1 kHz physics and wrench, reference, vision,
controller, recorder, safety) under ``tdacm up``. Every ``--sample-s`` it reads each service's
RSS (psutil) and the newest ``health/<service>`` of each. Reported against issue 8's goals:

- RSS growth of every service after ``--warmup-s``, goal < 5%: the level (median) of its last
  ``--level-s`` against that of its first ``--level-s`` after warm-up (``level_growth_pct``;
  each service against itself, in the same run), beside the single samples' last - first
  (``growth_pct``, which one burst on the last sample sets), the peak and the slope over the
  second half;
- the recorder loses nothing: its health shows no drops or transport gaps on any topic, and its
  final log line's "(0 dropped, 0 transport gaps)";
- no health counter shows drops: the sum of ``drops`` over every topic of every service, and
  every trip of the supervisor during the run (with its reasons; each is reset at once, and
  the thresholds are deploy/config/safety.yaml's shared-CPU ones so that the loop stays closed).

Not part of the test suite (10 minutes):

    python benchmarks/soak.py --minutes 10 > soak.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import re
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import contextlib

from schemas import runtime_pb2
from services.runtime.bus import decode, key
from tests.safety.faultstack import FaultStack

Samples = dict[str, list[tuple[float, int]]]  # service: (s after the first OK, bytes)
NAMES = ["sim", "reference", "vision", "controller", "recorder", "safety"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--warmup-s", type=float, default=60.0)
    ap.add_argument("--sample-s", type=float, default=10.0)
    ap.add_argument("--level-s", type=float, default=120.0,
                    help="s at each end (after warm-up) whose median RSS is the level compared")
    ap.add_argument("--ft-hz", type=float, default=1000.0, help="F/T stream rate (issue: 1 kHz)")
    ap.add_argument("--command-rate-hz", type=float, default=250.0,
                    help="controller's vehicle/cmd and arm/cmd rate (0: one per step, 1 kHz)")
    ap.add_argument("--status-rate-hz", type=float, default=100.0,
                    help="controller/status rate (0: one per step)")
    return ap


def _soak(args: argparse.Namespace, on_health: Any
          ) -> tuple[Samples, Samples, list[list[str]], int | None, str]:
    """The stack for ``args.minutes``, resetting every trip: each service's RSS and shared
    (file pages and mapped Zenoh shared memory) samples, the trips' reasons, the launcher's
    exit status and its output."""
    with tempfile.TemporaryDirectory(prefix="tdacm-soak-") as d:
        # the shared-CPU thresholds of deploy/config/safety.yaml: this run is about memory and
        # loss with the loop closed throughout (benchmarks/faults.py times the defaults), and a
        # trip would stop the loop and unload the box; any trip is still reported and reset
        stack = FaultStack("sim-safety.yaml", {"TDACM_REC_OUT": str(Path(d) / "soak.mcap"),
                                               "TDACM_FT_HZ": str(args.ft_hz),
                                               "TDACM_CMD_RATE": str(args.command_rate_hz),
                                               "TDACM_STATUS_RATE": str(args.status_rate_hz),
                                               "TDACM_WRENCH_TIMEOUT": "0.2",
                                               "TDACM_LINES_TIMEOUT": "1.0",
                                               "TDACM_VEHICLE_TIMEOUT": "0.5"},
                           watch=("safety/state",))  # not the kHz streams: the stack's cores
        rss: Samples = {}
        # of which file pages and mapped Zenoh shared memory (other publishers' SHM pools: a
        # reader's RSS grows when the pool of a publisher it reads grows)
        shared: Samples = {}
        try:
            bus = stack.connect()
            sub = bus.session.declare_subscriber(key("acm1", "health/*"), on_health)
            t_ok = stack.wait_ok(300)
            t_end = time.monotonic() + args.minutes * 60
            with tqdm(total=round(args.minutes * 60), unit="s", file=sys.stderr) as bar:
                while time.monotonic() < t_end and stack.launcher.alive():
                    now = time.monotonic()
                    if stack.latched_state() is not None:
                        stack.reset("soak")  # the reasons are kept in the log (safety_trips)
                    for n in NAMES:
                        with contextlib.suppress(LookupError, psutil.Error):
                            mi = psutil.Process(stack.pid_of(n)).memory_info()
                            rss.setdefault(n, []).append((now - t_ok, mi.rss))
                            shared.setdefault(n, []).append((now - t_ok, mi.shared))
                    time.sleep(args.sample_s)
                    bar.update(round(time.monotonic() - now))
            sub.undeclare()
            states = stack.log.get("safety/state", t_ok)
            trips = [list(b.reasons) for (_, a), (_, b) in itertools.pairwise(states)
                     if b.latched and not a.latched]
        finally:
            rc = stack.close()
        return rss, shared, trips, rc, stack.launcher.output()


def _growth(rss: Samples, shared: Samples, warmup_s: float, level_s: float
            ) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """Each service's RSS after warm-up (MB, %): first and last samples, levels, peak; and
    the slope (MB/min) over the second half of the run."""
    growth = {}
    slope = {}  # MB/min over the second half of the run: ~0 for a plateau, > 0 for a leak
    for n, xs in rss.items():
        after = [(t, r) for t, r in xs if t >= warmup_s]
        if len(after) >= 2:
            r0, r1 = after[0][1], after[-1][1]
            # a sample is one instant: a burst the service absorbs and frees again (its queues
            # drained, the heap trimmed) sets "last - first" if it falls on the last sample; the
            # medians of the first and the last --level-s after warm-up are the level it runs at
            m0, m1 = _levels(after, level_s)
            s0, s1 = _levels([(t, v) for t, v in shared[n] if t >= warmup_s], level_s)
            growth[n] = {"rss_mb_start": round(r0 / 2**20, 1), "rss_mb_end": round(r1 / 2**20, 1),
                         "growth_pct": round(100 * (r1 - r0) / r0, 2),
                         "level_mb_start": round(m0 / 2**20, 1),
                         "level_mb_end": round(m1 / 2**20, 1),
                         "level_growth_pct": round(100 * (m1 - m0) / m0, 2),
                         "shared_level_mb_start": round(s0 / 2**20, 1),
                         "shared_level_mb_end": round(s1 / 2**20, 1),
                         "peak_mb": round(max(r for _, r in after) / 2**20, 1)}
        half = [(t, r) for t, r in xs if t >= (warmup_s + xs[-1][0]) / 2]
        if len(half) >= 3:
            tt, rr = zip(*half, strict=True)
            slope[n] = round(float(np.polyfit(np.array(tt) / 60, np.array(rr) / 2**20, 1)[0]), 3)
    return growth, slope


def _recorder(rec: runtime_pb2.Health | None) -> tuple[dict[str, int], dict[str, dict[str, int]]]:
    """The recorder's loss counters and its topics with drops or sequence gaps."""
    rec_values = {k: int(v) for k, v in (rec.counters.items() if rec else [])
                  if k in ("queue_depth_max", "heap_trims", "dropped", "transport_gaps",
                           "unrecovered")}
    rec_topics = {t.topic: {"drops": int(t.drops), "seq_gaps": int(t.seq_gaps)}
                  for t in (rec.topics if rec else []) if t.drops or t.seq_gaps}
    return rec_values, rec_topics


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from benchmarks.faults import warm
    warm()
    health: dict[str, runtime_pb2.Health] = {}
    lock = threading.Lock()

    def on_health(sample: Any) -> None:
        try:
            m = decode(runtime_pb2.Health, sample.payload.to_bytes(), str(sample.encoding))
        except Exception:
            return
        with lock:
            health[m.service] = m

    rss, shared, trips, rc, out = _soak(args, on_health)
    growth, slope = _growth(rss, shared, args.warmup_s, args.level_s)
    with lock:
        drops = {s: sum(int(t.drops) for t in h.topics) for s, h in health.items()}
        rec = health.get("recorder")
    rec_values, rec_topics = _recorder(rec)
    final = re.findall(r"recorded (\d+) messages \((\d+) dropped, (\d+) transport gaps\)", out)
    print(json.dumps({
        "benchmark": "soak", "minutes": args.minutes, "ft_hz": args.ft_hz,
        "command_rate_hz": args.command_rate_hz, "status_rate_hz": args.status_rate_hz,
        "host": platform.node(),
        "cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2), "launcher_rc": rc,
        "rss": growth, "rss_goal_pct": 5.0,
        "max_rss_growth_pct": max((g["growth_pct"] for g in growth.values()), default=None),
        "max_rss_level_growth_pct": max((g["level_growth_pct"] for g in growth.values()),
                                        default=None),
        "rss_slope_mb_per_min_second_half": slope,
        "recorder_final": [dict(zip(("messages", "dropped", "gaps"), map(int, f), strict=True))
                           for f in final],
        "recorder_topics_with_loss": rec_topics, "recorder_health": rec_values,
        "recorder_rss_mb": [(round(t), round(r / 2**20, 1)) for t, r in rss.get("recorder", [])
                            if t >= args.warmup_s][::3],
        # every service's RSS about every 30 s after warm-up: when a step came, and to whom
        "rss_mb_30s": {n: [(round(t), round(r / 2**20, 1)) for t, r in xs
                           if t >= args.warmup_s][::max(1, round(30 / args.sample_s))]
                       for n, xs in rss.items()},
        "health_drops_by_service": drops,
        "safety_trips": trips}, indent=1))
    return 0


def _levels(after: list[tuple[float, int]], level_s: float) -> tuple[float, float]:
    """Medians of the first and of the last ``level_s`` of (t, value) samples (after warm-up)."""
    first = [v for t, v in after if t < after[0][0] + level_s]
    last = [v for t, v in after if t > after[-1][0] - level_s]
    return float(np.median(first)), float(np.median(last))


if __name__ == "__main__":
    sys.exit(main())
