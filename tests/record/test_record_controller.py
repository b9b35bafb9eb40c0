"""Replay into the real controller service, record, resim: the controller's logged commands.

1. An input log (lines 30 Hz, wrench 200 Hz, vehicle state 50 Hz, reference, the supervisor's
   safety/state OK at 10 Hz, without which the controller holds) is replayed with
   its original timing into ``tdacm run controller`` alone, while the recorder records inputs
   and the controller's commands: a log of the same code, made by real processes.
2. ``tdacm resim --service controller`` on that log reproduces every logged command within
   1e-9, bit-identically on two runs.
3. Replaying that log's inputs into a fresh controller reproduces its logged commands within
   tolerance (live: the order of inputs inside one loop pass is the loop's, not the log's).

Resim feeds the triggering inputs (lines, wrench) in the order the logged statuses say the
service ran them, and each held input (vehicle state, reference) before the first step whose
status names it (``vehicle_seq``, ...), so it reproduces a starved loop's passes too.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from schemas import controller_pb2, force_pb2, runtime_pb2, safety_pb2, vehicle_pb2, vision_pb2
from services.recorder.writer import McapFileSink, Recorder
from services.runtime.logfile import LogFile
from tests.support.bus import Bus

ROOT = Path(__file__).resolve().parents[2]
SECONDS = 1.5
CONTROLLER_SETS = ("auto_start=true", "jacobian=camera")
INPUTS = ["safety/state", "vision/lines", "force/wrench", "vehicle/state", "controller/reference"]
OUTPUTS = ["vehicle/cmd", "arm/cmd", "controller/status"]
S_D = [(0.3, 0.05), (2.4, -0.02), (-1.9, 0.04)]  # (theta, rho) of the 3 reference lines
RESIM_TOL = 1e-9
REPLAY_TOL = 1e-3  # median |command difference| (m/s, rad/s) of a live replay, step by step
REPLAY_MIN_COMMON = 0.5  # fraction of the logged steps the replayed controller also ran
LEAD_MS = 60  # vehicle state and reference lead the lines and wrench by this


def _input_log(path: Path) -> None:
    rec = Recorder(McapFileSink(path))
    seq: dict[str, int] = {}

    def put(topic: str, msg, t: int) -> None:
        seq[topic] = seq.get(topic, 0) + 1
        msg.header.seq = seq[topic]
        rec.offer("tdacm/acm1/" + topic, topic, msg.DESCRIPTOR.full_name,
                  msg.SerializeToString(), t, seq[topic])

    t0 = 10_000_000_000
    ref = controller_pb2.Reference(line_ids=[0, 1, 2], f_dn=2.5)
    for th, rho in S_D:
        ref.s_d.extend([th, rho])
        ref.s_d_dot.extend([0.0, 0.0])
    n_ms = int(SECONDS * 1000)
    for ms in range(n_ms):
        t = t0 + ms * 1_000_000
        if ms % 100 == 0:  # the supervisor's OK at its 10 Hz: the controller moves only on it
            ok = safety_pb2.SafetyState(level=safety_pb2.SafetyState.OK)
            ok.header.stamp_ns = t
            put("safety/state", ok, t)
        if ms % 500 == 0:
            ref.header.stamp_ns = t
            put("controller/reference", ref, t)
        if ms % 20 == 0:
            v = vehicle_pb2.VehicleState(mode="SIM", armed=True, offboard=True, link_ok=True)
            v.header.stamp_ns = t
            v.pose.position.z, v.pose.orientation.w = 1.0, 1.0
            put("vehicle/state", v, t)
        if ms < LEAD_MS:  # state and reference first: see the module docstring
            continue
        if ms % 5 == 0:
            w = force_pb2.WrenchStamped()
            w.header.stamp_ns = t
            w.wrench.linear.z = 2.0 + 0.5 * math.sin(ms * 0.01)
            put("force/wrench", w, t)
        if ms % 33 == 0:
            lf = vision_pb2.LineFeatures(n_reference=3, backend="test")
            lf.header.stamp_ns = t
            decay = math.exp(-ms / 1000.0)
            for i, (th, rho) in enumerate(S_D):
                lf.lines.add(id=i, theta=th + 0.05 * decay, rho=rho - 0.01 * decay, score=1.0)
            put("vision/lines", lf, t)
    rec.close()


def _run(run_service, bus: Bus, replay_file: Path, out: Path, include: list[str]) -> None:
    ctl = run_service("controller", *CONTROLLER_SETS)
    rec = run_service("recorder", f"out={out}", f"topics={INPUTS + OUTPUTS}")
    bus.wait_for("health/controller", runtime_pb2.Health, timeout=60)
    bus.wait_for("health/recorder", runtime_pb2.Health, timeout=30)
    # force: the log's safety/state drives a live controller on purpose (a replay bench)
    rp = run_service("recorder.replay", f"file={replay_file}", f"include={include}",
                     "force=true")
    assert rp.wait(60) == 0, rp.output()
    assert ctl.stop() == 0, ctl.output()
    assert rec.stop() == 0, rec.output()


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("ctl")
    _input_log(d / "inputs.mcap")
    return {"inputs": d / "inputs.mcap", "run1": d / "run1.mcap", "run2": d / "run2.mcap"}


def _resim(path: Path) -> dict:
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "resim", str(path),
                        "--service", "controller", "--json",
                        *[a for s in CONTROLLER_SETS for a in ("--set", s)]],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode in (0, 1), r.stderr
    return json.loads(r.stdout)


def _clean_steps(path: Path) -> int:
    """Statuses before the first one the log cannot replay exactly: a status lost before the
    recorder, or one whose trigger or held lines, wrench or vehicle state never reached it.
    Everything else (a starved loop pass, a receive ring that replaced a sample, a state taken
    in the middle of a pass) the statuses' seqs let resim reproduce."""
    lf = LogFile(path)
    seen = {(m.topic, lf.decode(m).header.seq) for m in lf.messages(topics=INPUTS)}
    topic_of = {"lines": "vision/lines", "wrench": "force/wrench"}
    prev_seq, n = None, 0
    for n, m in enumerate(lf.ordered(topics=["controller/status"])):
        st = lf.decode(m)
        if prev_seq is not None and m.sequence != prev_seq + 1:
            return n
        if st.trigger == "safety" and st.input_seq == 0:
            return n  # a HOLD of the controller's own (no fresh safety/state): not in the log
        named = [(topic_of.get(st.trigger, ""), st.input_seq), ("vision/lines", st.lines_seq),
                 ("force/wrench", st.wrench_seq), ("vehicle/state", st.vehicle_seq)]
        if any(seq and (topic, seq) not in seen for topic, seq in named):
            return n
        prev_seq = m.sequence
    return n + 1


def _commands(path: Path) -> dict[str, list]:
    lf = LogFile(path)
    return {t: [lf.decode(m) for m in lf.ordered(topics=[t])] for t in OUTPUTS}


def test_controller_replay_record_resim(logs, run_service, bus: Bus) -> None:
    _run(run_service, bus, logs["inputs"], logs["run1"], INPUTS)
    cmds = _commands(logs["run1"])
    n_steps = len(cmds["controller/status"])
    assert n_steps > 100  # a loop step per wrench and lines message it got (load drops some)
    modes = {s.mode for s in cmds["controller/status"]}
    assert modes & {"contact", "approach", "free_flight"}, modes
    assert any(abs(c.velocity.x) + abs(c.velocity.y) + abs(c.velocity.z) > 0
               for c in cmds["vehicle/cmd"])

    # resim of the live log: bit-identical twice; every logged command within 1e-9 up to the
    # first step the log cannot replay exactly (a status, or an input a step ran on, lost
    # before the recorder): short of such a loss, that is the whole run, loaded or not
    a, b = _resim(logs["run1"]), _resim(logs["run1"])
    assert a["digest"] == b["digest"]
    clean = _clean_steps(logs["run1"])
    assert clean >= 1, clean
    for topic in OUTPUTS:
        rep = a["topics"][topic]
        assert rep["matched"] > 0, topic
        first_bad = min((f["first_index"] for f in rep["fields"].values()
                         if f["out_of_tolerance"]), default=None)
        if clean == n_steps:
            assert rep["ok"], json.dumps(rep)[:2000]
            for name, f in rep["fields"].items():
                assert f["max_abs"] <= RESIM_TOL, (topic, name, f)
        else:
            assert first_bad is None or first_bad >= clean, (topic, first_bad, clean)

    # replay of that log (inputs only) into a fresh controller: the same commands, step by
    # step (steps keyed by their trigger), within tolerance. Live, a loop pass can hold more
    # than one input when the machine is loaded, and a state held one step earlier or later
    # shifts the adaptive terms a little (up to ~0.08 m/s at the 90th percentile at load 12 on
    # 2 cores): so the check is on the median
    _run(run_service, bus, logs["run1"], logs["run2"], INPUTS)
    again = _commands(logs["run2"])
    key1 = {(s.trigger, s.input_seq): s for s in cmds["controller/status"]}
    key2 = {(s.trigger, s.input_seq): s for s in again["controller/status"]}
    both = sorted(set(key1) & set(key2), key=lambda k: key1[k].header.stamp_ns)
    assert len(both) >= REPLAY_MIN_COMMON * len(key1), (len(both), len(key1))
    v1 = {c.header.stamp_ns: c for c in cmds["vehicle/cmd"]}
    v2 = {c.header.stamp_ns: c for c in again["vehicle/cmd"]}
    diffs = []
    for k in both:
        t = key1[k].header.stamp_ns
        if t in v1 and t in v2:
            a1, a2 = v1[t], v2[t]
            diffs.append(max(abs(a1.velocity.x - a2.velocity.x), abs(a1.velocity.y - a2.velocity.y),
                             abs(a1.velocity.z - a2.velocity.z), abs(a1.yaw_rate - a2.yaw_rate)))
    diffs.sort()
    assert diffs and diffs[len(diffs) // 2] <= REPLAY_TOL, diffs[len(diffs) // 2]
