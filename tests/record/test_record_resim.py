"""Resim: lock-step by stamps, reproduction of a log of the same code, bit-identical reruns,
per-field tolerances and the diff report of a changed core.

The "live" log is produced the way the service produces it: the core runs on the inputs in
arrival order (stamps jittered by transport), and inputs and outputs go through the recorder's
sink with receive times as log times.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from schemas import controller_pb2, force_pb2
from services.recorder.resim import Tolerance, load_target, parse_tolerance, resim
from services.recorder.writer import McapFileSink, Recorder
from tests.record.resim_helpers import WrenchFilter

ROOT = Path(__file__).resolve().parents[2]
N = 800
SAME = "tests.record.resim_helpers:same"
CHANGED = "tests.record.resim_helpers:changed"
REPRO_TOL = 1e-9


def _live_log(path: Path, seed: int = 4) -> None:
    rng = np.random.default_rng(seed)
    core = WrenchFilter()
    rec = Recorder(McapFileSink(path))
    seqs: dict[str, int] = {}

    def put(topic: str, msg, log_time: int) -> None:
        seqs[topic] = seqs.get(topic, 0) + 1
        rec.offer("tdacm/acm1/" + topic, topic, msg.DESCRIPTOR.full_name,
                  msg.SerializeToString(), log_time, seqs[topic])

    events = []
    for i in range(N):
        t = 1_000_000_000 + i * 1_000_000
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns = t
        w.wrench.linear.z = -2.5 + 0.3 * math.sin(i * 0.01) + 0.05 * rng.standard_normal()
        w.wrench.angular.x = 0.01 * rng.standard_normal()
        events.append((t + int(rng.integers(50_000, 400_000)), "force/wrench", w))
        if i % 200 == 0:
            r = controller_pb2.Reference(f_dn=2.5 if i < 400 else 0.5)
            r.header.stamp_ns = t + 500_000
            # delivered late: after some of the next wrenches (stamped later) in most runs
            events.append((t + 1_300_000, "controller/reference", r))
    events.sort(key=lambda e: e[0])  # arrival order; stamps stay monotonic per topic
    for log_time, topic, msg in events:
        put(topic, msg, log_time)
        for out_topic, out in core.feed(topic, msg):
            put(out_topic, out, log_time + 20_000)
    rec.close()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("resim") / "live.mcap"
    _live_log(p)
    return p


def test_reproduces_a_log_of_the_same_code(live: Path) -> None:
    rep = resim(live, load_target(SAME))
    assert rep.ok, rep.format()
    filt = rep.topics["force/filtered"]
    assert filt.logged == filt.resim == filt.matched == N
    assert rep.topics["controller/status"].matched > 0
    for f in filt.fields.values():
        assert f.max_abs <= REPRO_TOL, f
    assert rep.inputs_fed == N + N // 200


def test_bit_identical_across_runs_cli(live: Path) -> None:
    outs = []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-m", "services.cli.main", "resim", str(live),
                            "--target", SAME, "--json"], cwd=ROOT, capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 0, r.stderr + r.stdout
        outs.append(json.loads(r.stdout))
    assert outs[0]["digest"] == outs[1]["digest"]
    assert outs[0]["ok"] is True


def test_changed_core_gives_a_diff_report(live: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "resim", str(live),
                        "--target", CHANGED], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1, r.stderr + r.stdout
    assert "DIFFERENCES" in r.stdout and "!! wrench.linear.z" in r.stdout
    rep = resim(live, load_target(CHANGED))
    bad = rep.topics["force/filtered"].fields["wrench.linear.z"]
    assert bad.out_of_tolerance > 0 and 1e-6 < bad.max_abs < 0.1
    # a loose per-field tolerance accepts the change on those fields only
    loose = {"force/filtered.wrench.*": Tolerance(abs=0.1),
             "controller/status.e_f": Tolerance(abs=0.1),
             "controller/status.f_n": Tolerance(abs=0.1)}
    assert resim(live, load_target(CHANGED), loose).ok


def test_stamp_order_shows_what_transport_jitter_changed(live: Path) -> None:
    """The late references: by stamp, the wrenches that overtook them see the new f_dn."""
    by_stamp = resim(live, load_target(SAME), order="stamp")
    assert by_stamp.digest != resim(live, load_target(SAME), order="log").digest
    assert not by_stamp.ok
    ef = by_stamp.topics["controller/status"].fields["e_f"]
    assert 0 < ef.out_of_tolerance < 50  # only the few steps around a late reference
    # the filter does not depend on the reference: identical either way
    assert by_stamp.topics["force/filtered"].failures == 0


def test_parse_tolerance() -> None:
    t = parse_tolerance(["arm/cmd.values*=1e-6:1e-3", "x.y=2"])
    assert t == {"arm/cmd.values*": Tolerance(1e-6, 1e-3), "x.y": Tolerance(2.0, 0.0)}
