"""CPU, messages, memory and loop delay per service of a running stack (issue 18, item 1).

    .venv/bin/python benchmarks/stack_cpu.py [--stack deploy/sim.yaml] [--seconds 20]
        [--warmup 5] [--png out.png] [--set TDACM_FT_RATE=1000 ...]

``tdacm up STACK`` on free loopback ports (every ``${TDACM_..._PORT}`` of the compose file, so
deploy/hil.yaml's device protocols never meet another stack), the recorder into a temp dir.
Once every service has started and each that publishes health has been heard, ``--warmup`` s
pass, then ``--seconds`` s are measured. ``--set KEY=VAL``: an environment variable of the
stack (the compose file's substitutions: ``TDACM_SIM_DYNAMICS=kinematic``,
``TDACM_FT_RATE=1000``, ...); repeatable.

Per service (its compose name), over the window:

- ``cpu_pct``: user + system CPU of the service's OS process and every process below it
  (psutil), % of one core;
- ``in_per_s`` / ``out_per_s``: from the service's own ``health/<instance>`` (the runtime's
  TopicStats, cumulative counts): the change of the counts between the first and the last
  health message inside the window over their ``uptime_s`` difference. In: every sample that
  reached an input (handled, superseded by a newer one before it was handled, or dropped by a
  full queue); out: every put. ``handled_per_s``: the inputs' handled samples alone.
  ``topics_hz``: the same per topic (``in:`` / ``out:``). The router declares no topics: its
  figures are derived, in = every client's puts, out = every client's received samples (on one
  router every sample passes it). A process without health (the tendons and vehicle emulators
  are plain programs) has null messages;
- ``cpu_us_per_msg``: CPU time over (in + out) messages;
- ``rss_mib``: resident memory of the process tree, the largest of the 1 s samples.

``totals``: the sums over the services (messages: the services' own, not the router's derived
ones, which count each sample again), CPU µs per message = all CPU (router included) over them.
``groups.onboard``: the same for the aircraft's onboard set (router, force, vision, controller,
safety, tendons, vehicle) where the stack has all of it: deploy/hil.yaml runs the very services
of deploy/aircraft.yaml against the emulators (without its TLS and access control).
``launcher``: ``tdacm up`` itself, not in the totals. ``host``: what the rest of this machine
used meanwhile (all CPUs' busy time minus the stack's): the figures are only as good as the
machine was quiet.

``loop`` (from the stack's own recording, the window's messages by the recorder's receive
time):

- ``sense_to_command_ms``: a ``force/wrench`` sensed to the ``arm/cmd`` the controller
  computed on it (the command carries the wrench's stamp) as the recorder received it, wall
  time. Sensed: the wrench's stamp where a device service stamps it by the wall clock (the
  force service of deploy/hil.yaml); the recorder's receipt of it where the sim stamps it in
  sim time (deploy/sim.yaml; the controller, a peer of the recorder on the router, gets it as
  late). The command's receipt stands for its acting where the sim takes it (deploy/sim.yaml:
  another peer, it applies the newest command at its next physics step, 1 ms); on
  deploy/hil.yaml it is the command reaching the tendons and vehicle services, without their
  device links (CAN, MAVLink) and the emulators. ``wrench_rx_to_command_rx_ms``: receipt to
  receipt in both stacks;
- ``loop_delay_ms``: wrench sensed to command acting, ``sense_to_command_ms``'s median;
- ``sensed_to_motion_ms``: services.experiments.score.loop_delay_ms (what ``tdacm experiment
  score`` and the deploy tests call the loop delay), the lag (sim time) that best aligns the
  arm's strain rates (``arm/state``) with the commanded ones per 2 s window; a command carries
  the stamp of the input it was computed on, so this is sensed to the arm moving as
  commanded, the plant's response included: on the kinematic plant (commands realised
  exactly) the loop delay in sim time, on the full dynamics the compliant arm's lag as well.
  Windows where no lag up to 400 ms aligns them are left out (``windows_at_bound``); null
  without enough motion;
- ``controller_compute_us``: ``controller/status.compute_ns`` of the wrench-triggered steps
  (wall clock); ``controller_compute_cpu_us``: their ``compute_cpu_ns`` (the loop thread's CPU
  time: on a saturated host the difference is the other processes' preemption);
- ``sim_rtf``: the sim's own real-time factor (``sim/truth``).

Prints one JSON object; ``--png`` writes a bar chart (CPU % and CPU µs per message per
service). Progress goes to stderr (logging).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import queue
import re
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.stack_cpu_plot import plot  # noqa: E402
from benchmarks.stackrun import StackRun, cpu_delta_s, cpu_s, port_env, rss_bytes, tree  # noqa: E402
from schemas import runtime_pb2  # noqa: E402
from services.cli.compose import load_stack  # noqa: E402
from tests.support.bus import Bus  # noqa: E402

log = logging.getLogger("stack_cpu")

ONBOARD = ("router", "force", "vision", "controller", "safety", "tendons", "vehicle")
"""The aircraft's onboard set (issue 18; deploy/aircraft.yaml less its recorder)."""
ROUTER_NAMES = ("router", "aircraft-router")
RECORDER_IN = ("written", "dropped")
"""The recorder's health counters of what reached it (it takes samples off its own Zenoh FIFO,
not through runtime subscriptions: services/recorder/service.py)."""
SCORE_MAX_MS = 400
"""ms: the largest lag score.loop_delay_ms tries between commanded and sensed strain rates."""
START_TIMEOUT_S = 240.0
"""s: a first start compiles the model's kernels."""
_TAG = re.compile(r"^(\S+)\s+\| \S+ \S+ [A-Z]+ \[([^\]]+)\]", re.M)


def parse_sets(items: list[str]) -> dict[str, str]:
    out = {}
    for s in items:
        k, sep, v = s.partition("=")
        if not sep or not k:
            raise SystemExit(f"--set wants KEY=VAL, got {s!r}")
        out[k] = v
    return out


class HealthLog:
    """Every ``health/*`` message with the wall time it came, by its ``service`` field."""

    def __init__(self, endpoint: str, robot: str) -> None:
        self.bus = Bus(endpoint, robot)
        self.q: queue.Queue[runtime_pb2.Health] = self.bus.subscribe("health/*", runtime_pb2.Health)
        self.msgs: dict[str, list[tuple[float, runtime_pb2.Health]]] = {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._drain, daemon=True)
        self._t.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.q.get(timeout=0.2)
            except queue.Empty:
                continue
            self.msgs.setdefault(m.service, []).append((time.time(), m))

    def heard(self) -> set[str]:
        return set(self.msgs)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.bus.close()


def publishes_health(argv: list[str]) -> bool:
    """Whether ``tdacm run NAME ...`` runs a runtime Service (``run_service``: it publishes
    ``health/<instance>``), from its module's source (services/cli/run.py's resolution); the
    tendons and vehicle emulators are plain programs."""
    if len(argv) < 3 or argv[0] != "tdacm" or argv[1] != "run":
        return False
    name = argv[2]
    mod = ("services/runtime/router.py" if name == "router" else
           f"services/{name.replace('.', '/')}.py" if "." in name else f"services/{name}/service.py")
    try:
        return "run_service(" in (ROOT / mod).read_text()
    except OSError:
        return False


def instances(output: str, names: list[str], heard: set[str]) -> dict[str, str | None]:
    """Compose name -> the health instance it publishes as: its own name if heard, else the
    ``[instance]`` tag of its log lines if heard (an emulator's instance is not its compose
    name), else None (no health)."""
    tags: dict[str, set[str]] = {}
    for m in _TAG.finditer(output):
        tags.setdefault(m[1], set()).add(m[2])
    out: dict[str, str | None] = {}
    for n in names:
        cand = [n, *sorted(tags.get(n, ()))]
        out[n] = next((c for c in cand if c in heard), None)
    return out


def topic_rates(msgs: list[tuple[float, runtime_pb2.Health]], w0: float, w1: float
                ) -> dict[str, Any] | None:
    """Rates over the window from the first and last health message received inside it."""
    inside = [m for t, m in msgs if w0 <= t <= w1]
    if len(inside) < 2:
        return None
    a, b = inside[0], inside[-1]
    dt = b.uptime_s - a.uptime_s
    if not dt > 0:
        return None

    def got(t: runtime_pb2.TopicStats) -> int:
        return int(t.count + t.superseded + t.drops) if not t.output else int(t.count)

    first = {(t.topic, t.output): t for t in a.topics}
    topics: dict[str, float] = {}
    handled = 0.0
    for t in b.topics:
        t0 = first.get((t.topic, t.output))
        n = got(t) - (got(t0) if t0 is not None else 0)
        topics[("out:" if t.output else "in:") + t.topic] = n / dt
        if not t.output:
            handled += (t.count - (t0.count if t0 is not None else 0)) / dt
    if not topics and "written" in b.counters:  # the recorder: its own FIFO, counters only
        n = sum(int(b.counters.get(c, 0)) - int(a.counters.get(c, 0)) for c in RECORDER_IN)
        topics["in:** (recorder: written + dropped)"] = handled = n / dt
    return {"in_per_s": sum(v for k, v in topics.items() if k.startswith("in:")),
            "out_per_s": sum(v for k, v in topics.items() if k.startswith("out:")),
            "handled_per_s": handled, "health_span_s": dt, "topics_hz": topics}


def _pct(xs: list[float] | np.ndarray) -> dict[str, float] | None:
    a = np.asarray(xs, dtype=float)
    if a.size == 0:
        return None
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "max": float(a.max()), "n": int(a.size)}


def loop_figures(mcap: Path, robot: str, w0_ns: int, w1_ns: int, sim_clock: bool
                 ) -> dict[str, Any]:
    """The ``loop`` block (module doc) from the recording's messages inside the window;
    ``sim_clock``: the wrenches are stamped in sim time (the sim publishes force/wrench)."""
    from mcap.reader import make_reader

    from schemas import arm_pb2, controller_pb2, force_pb2, sim_pb2
    from services.experiments.score import loop_delay_ms

    types = {"force/wrench": force_pb2.WrenchStamped, "arm/cmd": arm_pb2.ArmCommand,
             "arm/state": arm_pb2.ArmState, "controller/status": controller_pb2.ControllerStatus,
             "sim/truth": sim_pb2.SimTruth}
    # the recorder names channels by the relative topic (or the key, under another robot)
    channels = {**{t: t for t in types}, **{f"tdacm/{robot}/{t}": t for t in types}}
    got: dict[str, list[tuple[int, Any]]] = {t: [] for t in types}
    with mcap.open("rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(topics=list(channels)):
            if not w0_ns <= message.log_time <= w1_ns:
                continue
            t = channels[channel.topic]
            m = types[t]()
            m.ParseFromString(message.data)
            got[t].append((message.log_time, m))
    wrench_rx: dict[int, int] = {}
    for t, m in got["force/wrench"]:
        wrench_rx.setdefault(m.header.stamp_ns, t)
    cmds = got["arm/cmd"]
    rx = [(t - wrench_rx[m.header.stamp_ns]) * 1e-6 for t, m in cmds
          if m.header.stamp_ns in wrench_rx]
    # the device services stamp wall time (deploy/hil.yaml's force service): sensed -> the
    # command's receipt; the sim stamps sim time: from the wrench's receipt instead (the
    # recorder and the controller are peers on one router: both get it equally late)
    sensed = rx if sim_clock else [(t - m.header.stamp_ns) * 1e-6 for t, m in cmds
                                   if m.header.stamp_ns in wrench_rx]
    sc = loop_delay_ms([m for _, m in cmds], [m for _, m in got["arm/state"]],
                       max_ms=SCORE_MAX_MS)
    lags = [ms for _, ms in sc["schedule"]] if sc else []
    fit = [ms for ms in lags if ms < SCORE_MAX_MS - 1]  # at the bound: no lag aligns them
    motion = {**(_pct(fit) or {}), "windows": len(lags),
              "windows_at_bound": len(lags) - len(fit)} if lags else None
    status = [m for _, m in got["controller/status"]]
    wrench = [m for m in status if m.trigger == "wrench"]
    compute = [m.compute_ns * 1e-3 for m in wrench]
    compute_cpu = [m.compute_cpu_ns * 1e-3 for m in wrench]
    rtf = [m.real_time_factor for _, m in got["sim/truth"] if m.real_time_factor > 0]
    s2c = _pct(sensed)
    return {"loop_delay_ms": s2c["median"] if s2c else None, "sense_to_command_ms": s2c,
            "sensed_at": "recorder's receipt of the wrench" if sim_clock
            else "the wrench's stamp (wall clock)",
            "wrench_rx_to_command_rx_ms": _pct(rx), "commands_matched": len(rx),
            "commands": len(cmds), "sensed_to_motion_ms": motion,
            "controller_compute_us": _pct(compute),
            "controller_compute_cpu_us": _pct(compute_cpu), "sim_rtf": _pct(rtf)}


def _connect_health(run: StackRun, port: str, robot: str, deadline: float) -> HealthLog:
    """The health observer on the stack's router, once the router listens (by ``deadline``)."""
    while True:
        try:
            return HealthLog(f"tcp/127.0.0.1:{port}", robot)
        except Exception:
            if time.monotonic() > deadline or not run.up.alive():
                raise RuntimeError(f"no router:\n{run.output()[-3000:]}") from None
            time.sleep(0.5)


def _wait_healthy(run: StackRun, health: HealthLog, names: list[str], healthy: set[str],
                  deadline: float) -> dict[str, str | None]:
    """Wait (by ``deadline``) for every service to start and each of ``healthy`` to publish
    health; the health instance of each service."""
    all_started: float | None = None
    while True:
        pids, heard = run.pids(), health.heard()
        inst_of = instances(run.output(), names, heard)
        if all_started is None and set(pids) >= set(names):
            all_started = time.monotonic()
            log.info("every service started")
        if all_started is not None and all(inst_of[n] for n in healthy):
            return inst_of
        if time.monotonic() > deadline or not run.up.alive():
            raise RuntimeError(f"the stack did not come up (started {sorted(pids)}, health "
                               f"from {sorted(heard)}):\n{run.output()[-3000:]}")
        time.sleep(0.5)


def _window(run: StackRun, names: list[str], seconds: float) -> dict[str, Any]:
    """The measured window of ``seconds``: each service's process tree, CPU (s) at both ends,
    peak RSS (bytes) and nice; the launcher's, the host's and this process's CPU; the wall
    clock at both ends (s, ns); and which services restarted meanwhile."""
    pids = run.pids()
    me = psutil.Process()
    up_proc = psutil.Process(run.up.pid)
    trees = {n: tree(pids[n]) for n in names}
    w: dict[str, Any] = {"pids": pids, "trees": trees,
                         "nice": {n: _nice(pids[n]) for n in names},
                         "c0": {n: cpu_s(trees[n]) for n in names}, "l0": cpu_s([up_proc]),
                         "h0": psutil.cpu_times(), "m0": sum(me.cpu_times()[:2]),
                         "w0": time.time(), "w0_ns": time.time_ns()}
    t0 = time.perf_counter()
    rss: dict[str, int] = dict.fromkeys(names, 0)
    while (left := seconds - (time.perf_counter() - t0)) > 0:
        time.sleep(min(1.0, left))
        for n in names:
            trees[n] = tree(pids[n]) or trees[n]
            rss[n] = max(rss[n], rss_bytes(trees[n]))
        el = time.perf_counter() - t0
        if int(el) % 5 == 0 or left <= 1.0:
            busy = sum(cpu_delta_s(w["c0"][n], cpu_s(trees[n])) for n in names)
            log.info("%.0f / %g s: the stack at %.0f %% CPU", el, seconds, 100 * busy / el)
    w.update(c1={n: cpu_s(trees[n]) for n in names}, l1=cpu_s([up_proc]), h1=psutil.cpu_times(),
             m1=sum(me.cpu_times()[:2]), w1=time.time(), w1_ns=time.time_ns())
    w.update(wall=time.perf_counter() - t0, rss=rss,
             restarted=sorted(n for n in names if run.pids().get(n) != pids[n]))
    return w


def _service_rows(names: list[str], w: dict[str, Any], inst_of: dict[str, str | None],
                  health: HealthLog) -> dict[str, dict[str, Any]]:
    """Each service's CPU (%), peak RSS (MiB), processes, nice, health instance and message
    rates (/s; the routers' derived from their clients') and CPU per message (us)."""
    services: dict[str, dict[str, Any]] = {}
    for n in names:
        cpu = cpu_delta_s(w["c0"][n], w["c1"][n]) / w["wall"]
        inst = inst_of[n]
        rates = topic_rates(health.msgs.get(inst, []), w["w0"], w["w1"]) if inst else None
        services[n] = {"cpu_pct": 100 * cpu, "rss_mib": w["rss"][n] / 2**20,
                       "pid": w["pids"][n], "processes": len(w["trees"][n]),
                       "nice": w["nice"][n], "health": inst,
                       **(rates or {"in_per_s": None, "out_per_s": None, "handled_per_s": None})}
    clients = [s for n, s in services.items() if n not in ROUTER_NAMES]
    for r in ROUTER_NAMES:
        if r in services and services[r]["in_per_s"] in (None, 0.0):
            services[r]["in_per_s"] = sum(s["out_per_s"] or 0.0 for s in clients)
            services[r]["out_per_s"] = sum(s["in_per_s"] or 0.0 for s in clients)
            services[r]["messages"] = "derived: every client's puts in, received samples out"
    for s in services.values():
        msgs = (s["in_per_s"] or 0.0) + (s["out_per_s"] or 0.0)
        s["cpu_us_per_msg"] = (s["cpu_pct"] * 1e4 / msgs if msgs > 0 and s["in_per_s"] is not None
                               else None)
    return services


def measure(compose: Path, seconds: float, warmup: float, sets: dict[str, str],
            rec_dir: Path, log_path: Path | None = None) -> dict[str, Any]:
    env = {**sets}
    env.update(port_env(compose, env))
    env.setdefault("TDACM_REC_DIR", str(rec_dir))
    robot = env.get("TDACM_ROBOT", os.environ.get("TDACM_ROBOT", "acm1"))
    stack = load_stack(compose, env={**os.environ, **env})
    names = list(stack.order)
    healthy = {n for n in names if publishes_health(stack.services[n].argv)}
    port = env["TDACM_PORT"]
    log.info("%s: %d services (%s), port %s", compose, len(names), ", ".join(names), port)
    run = StackRun.start(compose, env, START_TIMEOUT_S + warmup + seconds + 60)
    health: HealthLog | None = None
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        health = _connect_health(run, port, robot, deadline)
        inst_of = _wait_healthy(run, health, names, healthy, deadline)
        log.info("up (%.0f s after the start); without health: %s; warm-up %g s",
                 time.monotonic() - deadline + START_TIMEOUT_S,
                 sorted(set(names) - healthy) or "none", warmup)
        time.sleep(warmup)
        w = _window(run, names, seconds)
    finally:
        if health is not None:
            health.close()
        log.info("stopping the stack")
        rc = run.stop()
        text = run.output()
        if log_path is not None:
            log_path.write_text(text)
        if rc != 0:
            log.warning("tdacm up exited with %s:\n%s", rc, "\n".join(
                ln for ln in text.splitlines() if " up " in ln[:40] and "exited" in ln)[-2000:])
    wall, restarted = w["wall"], w["restarted"]
    if restarted:
        log.warning("restarted during the window: %s", restarted)
    services = _service_rows(names, w, inst_of, health)
    host_busy = _busy(w["h1"]) - _busy(w["h0"])
    stack_cpu = sum(cpu_delta_s(w["c0"][n], w["c1"][n]) for n in names)
    launcher = cpu_delta_s(w["l0"], w["l1"])
    bench_cpu = w["m1"] - w["m0"]
    mcaps = sorted(Path(env["TDACM_REC_DIR"]).glob("*.mcap"))
    sim_wrench = "out:force/wrench" in services.get("sim", {}).get("topics_hz", {})
    loop = loop_figures(mcaps[-1], robot, w["w0_ns"], w["w1_ns"], sim_wrench) if mcaps else None
    groups = {}
    if all(_svc(services, n) for n in ONBOARD):
        groups["onboard"] = {"services": [_svc(services, n) for n in ONBOARD],
                             **_totals([services[_svc(services, n)] for n in ONBOARD])}
    return {"stack": str(compose), "env": sets, "window_s": round(wall, 2), "warmup_s": warmup,
            "launcher_rc": rc, "restarted_in_window": restarted, "services": services,
            "totals": _totals(list(services.values())), "groups": groups,
            "launcher": {"cpu_pct": 100 * launcher / wall},
            "host": {"cpu_count": os.cpu_count(), "loadavg_1min_after": os.getloadavg()[0],
                     "benchmark_cpu_pct": 100 * bench_cpu / wall,
                     "busy_pct": 100 * host_busy / wall,
                     "others_pct": 100 * (host_busy - stack_cpu - launcher - bench_cpu) / wall},
            "loop": loop}


def _svc(services: dict[str, Any], name: str) -> str | None:
    """The stack's compose name for an onboard service (the aircraft's router has its own)."""
    for n in ([name, "aircraft-router"] if name == "router" else [name]):
        if n in services:
            return n
    return None


def _busy(t: Any) -> float:
    return float(sum(t) - t.idle - getattr(t, "iowait", 0.0) - getattr(t, "guest", 0.0)
                 - getattr(t, "guest_nice", 0.0))


def _nice(pid: int) -> int | None:
    try:
        return psutil.Process(pid).nice()
    except psutil.Error:
        return None


def _totals(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """CPU and RSS over ``rows``; messages over those that are not the router's derived ones."""
    own = [r for r in rows if "messages" not in r]
    i = sum(r["in_per_s"] or 0.0 for r in own)
    o = sum(r["out_per_s"] or 0.0 for r in own)
    cpu = sum(r["cpu_pct"] for r in rows)
    return {"cpu_pct": cpu, "rss_mib": sum(r["rss_mib"] for r in rows), "in_per_s": i,
            "out_per_s": o, "cpu_us_per_msg": cpu * 1e4 / (i + o) if i + o > 0 else None}


def _finite(x: Any) -> Any:
    """NaN/inf (none expected) as null: the output stays strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stack", type=Path, default=ROOT / "deploy" / "sim.yaml")
    ap.add_argument("--seconds", type=float, default=20.0, help="the measured window, s")
    ap.add_argument("--warmup", type=float, default=5.0, help="s after start-up, not measured")
    ap.add_argument("--png", type=Path, help="write the bar chart here")
    ap.add_argument("--log", type=Path, help="write the launcher's output (every service's) here")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VAL",
                    help="environment variable of the stack (repeatable)")
    ap.add_argument("--env-file", action="append", default=[], type=Path, metavar="FILE",
                    help="KEY=VALUE lines for the stack, under --set (e.g. deploy/hil-2core.env)")
    a = ap.parse_args(argv)
    from services.cli.compose import read_env_file

    stack_env: dict[str, str] = {}
    for f in a.env_file:
        stack_env.update(read_env_file(f))
    stack_env.update(parse_sets(a.sets))
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s: %(message)s")
    compose = a.stack if a.stack.is_absolute() else (Path.cwd() / a.stack)
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="tdacm-stack-cpu-") as d:
        res = measure(compose.resolve(), a.seconds, a.warmup, stack_env, Path(d), a.log)
    res = {"benchmark": "stack_cpu", **res, "nice": os.nice(0), "loadavg_1min_before": load0,
           "timestamp_unix": time.time()}
    res["stack"] = os.path.relpath(res["stack"], ROOT)
    res = _finite(res)
    if a.png:
        plot(res, a.png)
        log.info("wrote %s", a.png)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
