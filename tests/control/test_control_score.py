"""Scoring a logged run (MCAP) gives the in-process Test 1 numbers: the path the distributed
stack's metrics take (sim/truth + controller/status + controller/reference)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from services.experiments.mcap_log import write_trace
from services.experiments.score import score_log
from tdacm import metrics as met
from tdacm.control.gains import PDPIGainModel
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import run

DECIMATION_TOL = 0.02
"""Relative difference allowed between 1 kHz arrays and the 10 ms-decimated log."""


def test_score_of_a_log_matches_the_arrays(tmp_path: Path) -> None:
    sc = replace(scn.test1("case1", duration=1.0), force_switch_time=0.5)
    tr = run(scn.make_controller("pd_pi", PDPIGainModel(K_p=4.0, K_pf=30.0, K_if=30.0),
                                 projection=True), sc)
    log = write_trace(tmp_path / "run.mcap", {"case1": tr}, "pd_pi", decimate=10)
    got = score_log(log, t_switch=0.5)
    ref = met.test1_metrics(tr.t, tr.E_s, tr.f_n, tr.f_dn, t_switch=0.5)
    assert got["samples"] > 90
    for k in ("f_n_before_N", "f_n_after_N"):
        assert got[k] == pytest.approx(ref[k], rel=DECIMATION_TOL)
    assert got["force_rmse_time_N"] == pytest.approx(ref["force_rmse_time_N"], rel=0.2)
    assert np.isfinite(got["vision_rmse_time"])


def test_wall_clock_status_is_put_on_sim_time(tmp_path: Path) -> None:
    """Hardware in the loop: the controller's status carries device (wall) stamps and the sim
    falls behind the wall clock (here by 0 to 300 ms over the run). Re-stamping a log that way,
    the recorder's receive time of sim/truth maps the status back onto sim time: the scores of
    status_clock='wall' are those of the original log, and ignoring the clock is not."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from schemas import controller_pb2

    sc = replace(scn.test1("case1", duration=1.0), force_switch_time=0.5)
    tr = run(scn.make_controller("pd_pi", PDPIGainModel(K_p=4.0, K_pf=30.0, K_if=30.0),
                                 projection=True), sc)
    log = write_trace(tmp_path / "run.mcap", {"case1": tr}, "pd_pi", decimate=10)
    t0: int | None = None

    def lag(stamp: int) -> int:  # ns the wall clock is ahead of sim time
        return 0 if t0 is None else int(0.3 * (stamp - t0))

    wall = tmp_path / "wall.mcap"
    with log.open("rb") as src, wall.open("wb") as dst:
        w = Writer(dst)
        w.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, ch, msg in make_reader(src).iter_messages():
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                     schemas.get(ch.schema_id, 0))
            data, log_time = msg.data, msg.log_time
            if ch.topic.endswith("sim/truth"):
                t0 = msg.log_time if t0 is None else t0
                log_time = msg.log_time + lag(msg.log_time)
            elif ch.topic.endswith("controller/status"):
                m = controller_pb2.ControllerStatus.FromString(msg.data)
                m.header.stamp_ns += lag(m.header.stamp_ns)
                data = m.SerializeToString()
            w.add_message(channels[ch.id], log_time=log_time, data=data,
                          publish_time=msg.publish_time)
        w.finish()
    ref = score_log(log, t_switch=0.5)
    got = score_log(wall, t_switch=0.5, status_clock="wall")
    naive = score_log(wall, t_switch=0.5)
    for k in ("f_n_before_N", "f_n_after_N", "force_rmse_time_N", "vision_rmse_time"):
        assert got[k] == pytest.approx(ref[k], rel=DECIMATION_TOL)
    assert abs(naive["f_n_after_N"] - ref["f_n_after_N"]) > 5 * DECIMATION_TOL * ref[
        "f_n_after_N"]
    with pytest.raises(ValueError, match="status_clock"):
        score_log(log, status_clock="gps")


def test_feature_latency_is_measured_on_sim_time(tmp_path: Path) -> None:
    """Lines sent 60 ms (of sim time) after their image, while the sim slips behind the wall
    clock by 0 to 0.5 s, both streams reaching the recorder 2 ms after they are sent: the
    latency is the 60 ms, not the slip."""
    from mcap_protobuf.writer import Writer

    from schemas import sim_pb2, vision_pb2
    from services.experiments.score import feature_latency_ms, read_log

    path = tmp_path / "lines.mcap"
    slip = 0.1  # s of wall clock per s of sim time

    def wall(sim_ns: int) -> int:
        return int(sim_ns * (1.0 + slip))

    with path.open("wb") as fh:
        w = Writer(fh)
        for k in range(5000):  # 5 s of sim time, truth at 1 kHz
            t = k * 1_000_000
            m = sim_pb2.SimTruth()
            m.header.stamp_ns = t
            w.write_message("sim/truth", m, log_time=wall(t) + 2_000_000, publish_time=wall(t))
            if k % 33 == 0 and k < 4900:  # a 30 Hz image at t, its lines 60 ms later
                ln = vision_pb2.LineFeatures()
                ln.header.stamp_ns = t
                lt = wall(t + 60_000_000) + 2_000_000
                w.write_message("vision/lines", ln, log_time=lt, publish_time=lt)
        w.finish()
    got = feature_latency_ms(read_log(path))
    assert got is not None and got["n"] == 149
    assert got["median"] == pytest.approx(60.0, abs=0.5)
    assert got["p90"] == pytest.approx(60.0, abs=0.5)


def test_safety_trips_leave_out_the_start_up_hold() -> None:
    """The supervisor holds until everything flows: that hold is not a trip; a level other
    than OK after the first OK is, with its reasons."""
    from schemas import safety_pb2
    from services.experiments.score import _acceptance, _safety_trips

    def st(ns: int, level: int, *why: str) -> safety_pb2.SafetyState:
        m = safety_pb2.SafetyState(level=level, reasons=list(why))
        m.header.stamp_ns = ns
        return m

    H, OK, R = safety_pb2.SafetyState.HOLD, safety_pb2.SafetyState.OK, safety_pb2.SafetyState.RETREAT
    calm = _safety_trips([st(1, H, "waiting for vision/lines"), st(2, OK), st(3, OK)])
    assert calm == {"states": 3, "ever_ok": True, "trips": []}
    tripped = _safety_trips([st(3, OK), st(1, H), st(2, OK), st(4, R, "buckling: f_n"), st(5, R)])
    assert tripped["trips"] == [{"stamp_ns": 4, "level": "RETREAT", "reasons": ["buckling: f_n"]}]
    never = _safety_trips([st(1, H, "waiting")])
    good = {"force_rel_error_before": 0.01, "force_rel_error_after": 0.04,
            "e_s_norm_before": 0.004, "e_s_norm_after": 0.009}
    assert _acceptance(good, calm)["pass"]
    assert not _acceptance(good, tripped)["pass"] and not _acceptance(good, never)["pass"]
    assert not _acceptance({**good, "force_rel_error_after": 0.06}, calm)["force_within_5pct"]
    assert not _acceptance({**good, "e_s_norm_before": 0.011}, calm)["pass"]


def test_a_run_too_short_for_the_switch_is_refused_clearly(tmp_path: Path) -> None:
    """A log that ends before the last 2 s ahead of the set-point switch has nothing to score
    there: a clear error naming the window, not numpy's empty-reduction error."""
    sc = replace(scn.test1("case1", duration=1.0), force_switch_time=0.5)
    tr = run(scn.make_controller("pd_pi"), sc)
    log = write_trace(tmp_path / "run.mcap", {"case1": tr}, "pd_pi", decimate=10)
    with pytest.raises(ValueError, match=r"too short to score"):
        score_log(log, t_switch=17.0)
