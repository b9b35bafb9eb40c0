"""One run of ``tdacm up deploy/sim.yaml --profile foxglove --profile ros2`` (the README's
command with both bridges) for the two bridges' stack tests: a Foxglove protocol client (not
the SDK) on the bridge's WebSocket and a session like a ROS 2 node's (rmw_zenoh's default peer)
on ``0/**``, side by side on the same live loop. Each test checks its own side; starting the
stack once for both saves a stack start and its run (about 40 s of CI).

The bridge's port is moved off 8765 (``TDACM_FOXGLOVE_PORT``) only because other runs may share
this machine; the deploy file's default is ws://127.0.0.1:8765.
"""

from __future__ import annotations

import queue
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from tests.support.foxglove_ws import FoxgloveClient
from tests.support.procs import REPO, Proc, free_port, tdacm_argv
from tests.support.rmw_peer import BRIDGED, KEY, RosSide

T = TypeVar("T")
RUN_S = 30  # --for: the stack's own end, if the Foxglove side has not stopped it first
START_TIMEOUT_S = 180.0  # the first start compiles the model's kernels
LISTEN_S = 12.0  # after the first Foxglove message, s of data to collect


@dataclass
class BridgesRun:
    """What both sides got, and how the stack ended."""

    rc: int | None
    output: str
    rec_dir: Path
    decoded: Counter[str] = field(default_factory=Counter)  # Foxglove: samples per topic
    errors: list[str] = field(default_factory=list)  # Foxglove: decode errors
    loop_load: float | None = None  # Foxglove: the bridge's health
    ros_samples: list[tuple[str, bytes, bytes | None]] = field(default_factory=list)
    tokens: set[str] = field(default_factory=set)  # ROS 2: liveliness tokens, all topics seen
    ros_errors: list[str] = field(default_factory=list)


def _wait(connect: Callable[[], T], up: Proc) -> T:
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            return connect()
        except Exception:
            assert time.monotonic() < deadline and up.alive(), up.output()[-3000:]
            time.sleep(0.5)


def _collect_ros(ros: RosSide, up: Proc, run: BridgesRun) -> None:
    """Every ROS-side sample until the stack exits; the tokens once every topic is seen (they
    live as long as the bridge does). Errors are kept for the test, not raised here."""
    seen: set[str] = set()
    deadline = time.monotonic() + RUN_S + START_TIMEOUT_S
    try:
        while (up.alive() or not ros.samples.empty()) and time.monotonic() < deadline:
            try:
                k, payload, att = ros.samples.get(timeout=0.5)
            except queue.Empty:
                continue
            run.ros_samples.append((k, payload, att))
            m = KEY.match(k)
            if m:
                seen.add("/" + m["topic"])
            if not run.tokens and seen >= set(BRIDGED) and up.alive():
                run.tokens |= ros.tokens()
    except Exception as exc:  # reported by the test, not lost in this thread
        run.ros_errors.append(repr(exc))


def _listen_foxglove(ws_port: int, up: Proc, run: BridgesRun) -> None:
    client = _wait(lambda: FoxgloveClient(f"ws://127.0.0.1:{ws_port}", timeout_s=2.0), up)
    client.pump(1.0)  # the advertisements
    first = time.monotonic() + 60.0
    end = None
    while end is None or time.monotonic() < end:
        assert time.monotonic() < first or end is not None, "no Foxglove data in 60 s"
        client.subscribe_new()  # a topic's channel appears with its first sample
        d = client.poll(0.5)
        if d is None:
            continue
        end = end or time.monotonic() + LISTEN_S
        try:
            m = d.decode()
            run.decoded[d.channel.topic] += 1
            if d.channel.topic == "health/foxglove":
                run.loop_load = m.loop_load  # type: ignore[attr-defined]
        except Exception as exc:  # reported by the test, not lost in this thread
            run.errors.append(f"{d.channel.topic}: {exc}")
    client.close()


def run_bridges_stack(tmp: Path) -> BridgesRun:
    """Start the stack, connect the ROS 2 side first (its sequences must start at 1), then
    the Foxglove client; stop the stack after ``LISTEN_S`` of Foxglove data."""
    port, ws_port = free_port(), free_port()
    env = {"TDACM_PORT": str(port), "TDACM_FOXGLOVE_PORT": str(ws_port), "TDACM_REC_DIR": str(tmp)}
    up = Proc(tdacm_argv("up", str(REPO / "deploy" / "sim.yaml"), "--profile", "foxglove",
                         "--profile", "ros2", "--for", str(RUN_S)), env=env, cwd=REPO)
    run = BridgesRun(None, "", tmp)
    ros = None
    collector = None
    try:
        ros = _wait(lambda: RosSide(f"tcp/127.0.0.1:{port}"), up)
        collector = threading.Thread(target=_collect_ros, args=(ros, up, run), daemon=True)
        collector.start()
        _listen_foxglove(ws_port, up, run)
    finally:
        up.signal(signal.SIGTERM)
        run.rc = up.wait(60)
        run.output = up.output()
        if collector is not None:
            collector.join(30.0)
        if ros is not None:
            ros.close()
    return run
