"""Score a recorded run (MCAP) with the in-process metrics: ``tdacm experiment score LOG``.

Reads ``*/sim/truth`` (normal force), ``*/controller/status`` (e_s) and
``*/controller/reference`` (f_dn) by schema name, puts them on the status stamps (the
controller's loop rate; the other two held from their latest sample) and applies
:func:`tdacm.metrics.test1_metrics`. With ``--compare metrics.json`` of
``tdacm experiment square`` it also prints the relative differences (the issue asks for the
distributed Test 1 within 10 % of the in-process run). Only the first ``duration`` s (Test 1's
25 s) are scored, as in process. It also measures the loop delay: the lag (sim time) between the
controller's strain-rate commands and the arm's strain rates, which the in-process run can then
be given (``tdacm experiment square --command-delay``).

Hardware in the loop (``deploy/hil.yaml``): the device services stamp with the wall clock, the
sim with its own (which falls behind when it slips), so ``status_clock="wall"`` maps each status
stamp onto sim time through the recorder's receive time of ``sim/truth`` (a monotone map from
log time to the truth's stamps).

Which of the two a log is comes from its settings records (``tdacm.settings.<instance>``,
services/runtime/provenance.py) when ``status_clock`` is ``auto``: a log that records a device
service (:data:`WALL_CLOCK_SERVICES`) is ``wall``, else ``sim``; a log without records
(recorded before 2026-12-22) is taken for the sim stack, with a note in ``run_settings``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from schemas import arm_pb2, codec, controller_pb2, force_pb2, safety_pb2, sim_pb2, vision_pb2
from services.runtime.logfile import LogFile
from services.runtime.provenance import recorded_services, settings_from_metadata
from tdacm import metrics as met

_TYPES = {"tdacm.v1.SimTruth": sim_pb2.SimTruth, "tdacm.v1.LineFeatures": vision_pb2.LineFeatures,
          "tdacm.v1.ControllerStatus": controller_pb2.ControllerStatus,
          "tdacm.v1.Reference": controller_pb2.Reference,
          "tdacm.v1.ArmCommand": arm_pb2.ArmCommand, "tdacm.v1.ArmState": arm_pb2.ArmState,
          "tdacm.v1.SafetyState": safety_pb2.SafetyState,
          "tdacm.v1.WrenchStamped": force_pb2.WrenchStamped}

FORCE_TOL = 0.05
"""The acceptance bar (issue 16): steady f_n within 5 % of each set-point, ..."""
E_S_MAX = 0.01
"""... mean ||e_s|| at most 0.01 over each phase's last 2 s (``e_s_norm_before``/``after``,
as the kinematic stack's Test 1 is judged), and no safety trip. The largest ||e_s|| there is
reported beside it: on the rendered, 30 Hz features single frames reach about twice the
mean."""


WALL_CLOCK_SERVICES = ("force", "mocap", "tendons", "vehicle")
"""The device services: they stamp with the wall clock (deploy/hil.yaml, the aircraft)."""


def run_settings(path: Path) -> dict[str, Any]:
    """What a log's settings records say: the services recorded, the status clock they imply
    (module doc), the controller's settings, and the version and revision that ran."""
    recs = recorded_services(LogFile(path).read_metadata())
    services = sorted({m.get("service", "") for m in recs.values()} - {""})
    if not recs:
        return {"source": "none: the log has no settings records (recorded before "
                          "2026-12-22); status clock taken as sim, pass --status-clock wall "
                          "for a HIL log", "services": [], "status_clock": "sim",
                "controller": None}
    ctl = next((m for i, m in sorted(recs.items()) if m.get("service") == "controller"), None)
    return {"source": "recorded", "services": services,
            "status_clock": "wall" if set(services) & set(WALL_CLOCK_SERVICES) else "sim",
            "controller": settings_from_metadata(ctl) if ctl is not None else None,
            "tdacm_version": sorted({m.get("tdacm_version", "") for m in recs.values()}),
            "git_revision": sorted({m.get("git_revision", "") for m in recs.values()})}


def _is(topic: str, name: str) -> bool:
    """``topic`` is ``name`` under any key prefix (not ``hil/name``, the HIL re-route)."""
    return topic == name or (topic.endswith("/" + name) and not topic.endswith("hil/" + name))


def read_log(path: Path, prefix: str = "") -> dict[str, list[Any]]:
    """Decoded truth, status and reference messages of a log, in log order; only topics that
    start with ``prefix`` (e.g. ``tdacm/acm1/``) when given. ``truth_log_ns``: the recorder's
    receive time (ns) of each truth message; ``lines`` (vision/lines) with ``lines_log_ns``;
    ``wrench`` (force/wrench)."""
    out: dict[str, list[Any]] = {"truth": [], "status": [], "reference": [], "arm_cmd": [],
                                 "arm_state": [], "truth_log_ns": [], "lines": [],
                                 "lines_log_ns": [], "safety": [], "wrench": []}
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            cls = _TYPES.get(schema.name if schema else "")
            if cls is None or not channel.topic.startswith(prefix):
                continue
            m = cls()
            m.ParseFromString(message.data)
            topic = channel.topic
            if _is(topic, "sim/truth"):
                out["truth"].append(m)
                out["truth_log_ns"].append(message.log_time)
            elif _is(topic, "controller/status"):
                out["status"].append(m)
            elif _is(topic, "controller/reference"):
                out["reference"].append(m)
            elif _is(topic, "arm/cmd"):
                out["arm_cmd"].append(m)
            elif _is(topic, "arm/state"):
                out["arm_state"].append(m)
            elif _is(topic, "safety/state"):
                out["safety"].append(m)
            elif _is(topic, "force/wrench"):
                out["wrench"].append(m)
            elif _is(topic, "vision/lines"):
                out["lines"].append(m)
                out["lines_log_ns"].append(message.log_time)
    return out


def loop_delay_ms(arm_cmd: list[Any], arm_state: list[Any], window_s: float = 2.0,
                  max_ms: int = 400, t0_ns: float | None = None) -> dict[str, Any] | None:
    """Lag (ms of sim time) that best aligns the arm's strain rates with the commanded ones,
    per ``window_s`` window (median, 90th percentile, max), or None without enough motion.
    ``schedule``: [(window start, s after ``t0_ns`` (default: the first command), lag ms), ...]
    per window with motion, the delay an in-process twin can replay as it varied
    (``Scenario.command_delay_schedule``)."""
    cmd = sorted((m.header.stamp_ns, codec.decode_doubles(m, "values", finite=False))
                 for m in arm_cmd if m.mode == arm_pb2.ArmCommand.STRAIN_RATE and len(m.values))
    st = sorted((m.header.stamp_ns, codec.decode_doubles(m, "q_dot", finite=False))
                for m in arm_state if len(m.q_dot) > 0)
    if len(cmd) < 10 or len(st) < 10 or len(cmd[0][1]) != len(st[0][1]):
        return None
    tc = np.array([t for t, _ in cmd], dtype=float)
    vc = np.stack([v for _, v in cmd])
    ts = np.array([t for t, _ in st], dtype=float)
    vs = np.stack([v for _, v in st])
    grid = np.arange(max(tc[0], ts[0]), min(tc[-1], ts[-1]), 1e6)  # 1 ms
    if grid.size < 2 * max_ms:
        return None
    c = np.stack([np.interp(grid, tc, vc[:, j]) for j in range(vc.shape[1])], 1)
    a = np.stack([np.interp(grid, ts, vs[:, j]) for j in range(vs.shape[1])], 1)
    n = int(window_s * 1000)
    origin = tc[0] if t0_ns is None else float(t0_ns)
    lags, schedule = [], []
    for w0 in range(0, grid.size - n - max_ms, n):
        cw = c[w0:w0 + n]
        if float(np.std(cw)) < 1e-4:
            continue
        err = [float(np.mean((a[w0 + k:w0 + k + n] - cw) ** 2)) for k in range(max_ms)]
        lags.append(int(np.argmin(err)))
        schedule.append((round((grid[w0] - origin) * 1e-9, 6), float(lags[-1])))
    if not lags:
        return None
    return {"median": float(np.median(lags)), "p90": float(np.percentile(lags, 90)),
            "max": float(np.max(lags)), "windows": len(lags), "schedule": schedule}


def force_loop_delay_ms(status: list[Any], wrench: list[Any], t0_ns: float,
                        window_s: float = 1.0, max_ms: int = 25) -> dict[str, Any] | None:
    """Lag (ms of sim time) of the force behind the law's commands, per ``window_s`` window in
    contact: the lag at which the force rate between consecutive ``force/wrench`` samples (the
    magnitude of the F/T force) is best fitted, by least squares with a constant gain per rate
    and an offset, by the law's output (``controller/status`` q_dot_des) held from its stamp
    that much earlier; the plant's kinematics barely change within a window. Where the
    controller steps on only some of the wrenches (it takes the newest when it is free) its
    commands are sparse and :func:`loop_delay_ms`, which interpolates them, reads the age of
    the command an arm/state sample shows, which includes how long it was held (about 4 ms
    more); this is the lag the force loop has. Both count the plant step a command acts in.
    Same keys as :func:`loop_delay_ms`; None without enough contact."""
    steps = sorted((m for m in status if len(m.q_dot_des) > 0), key=lambda m: m.header.stamp_ns)
    if len(steps) < 10 or len(wrench) < 10:
        return None
    tc = np.array([round((m.header.stamp_ns - t0_ns) * 1e-6) for m in steps])
    U = np.stack([codec.decode_doubles(m, "q_dot_des", finite=False) for m in steps])
    w = sorted(r for r in ((round((m.header.stamp_ns - t0_ns) * 1e-6), float(np.linalg.norm(
        codec.decode_wrench_vector(m.wrench, finite=False)[3:]))) for m in wrench)
        if np.isfinite(r[1]))  # a NaN sample (a fault test's) is no force rate
    tw = np.array([r[0] for r in w])
    fw = np.array([r[1] for r in w])
    N = int(max(tc[-1], tw[-1])) + 2
    idx = np.searchsorted(tc, np.arange(N), side="right") - 1  # the newest command by j ms
    held = np.where(idx[:, None] >= 0, U[np.maximum(idx, 0)], 0.0)
    contact = np.array([m.mode == "contact" for m in steps])[np.maximum(idx, 0)] & (idx >= 0)
    S = np.vstack([np.zeros(U.shape[1]), np.cumsum(held, axis=0)])  # S[j] = sum held[:j]
    a, b = tw[:-1], tw[1:]
    y = (fw[1:] - fw[:-1]) / ((b - a) * 1e-3 + 1e-12)
    use = (b > a) & (b - a <= 4) & (a - max_ms > max(tc[0], 0)) & contact[np.clip(a, 0, N - 1)]
    lags, schedule = [], []
    n = round(window_s * 1000)
    for w0 in range(0, N, n):
        sel = np.flatnonzero(use & (a >= w0) & (a < w0 + n))
        if sel.size < 100 or float(np.std(y[sel])) < 1e-6:
            continue
        err = []
        for lag in range(max_ms + 1):  # the rates of the steps ending in (a, b], lag ms back
            X = (S[b[sel] + 1 - lag] - S[a[sel] + 1 - lag]) / (b[sel] - a[sel])[:, None]
            X1 = np.hstack([X, np.ones((sel.size, 1))])
            c, *_ = np.linalg.lstsq(X1, y[sel], rcond=None)
            err.append(float(np.mean((X1 @ c - y[sel]) ** 2)))
        lags.append(int(np.argmin(err)))
        schedule.append((round(w0 * 1e-3, 6), float(lags[-1])))
    if len(lags) < 3:
        return None
    return {"median": float(np.median(lags)), "p90": float(np.percentile(lags, 90)),
            "max": float(np.max(lags)), "windows": len(lags), "schedule": schedule}


def law_steps_s(status: list[Any], t0_ns: float) -> tuple[float, ...]:
    """The sim times (s after ``t0_ns``) at which the controller stepped its law: the stamps
    of the statuses that carry its output (those of the wrench or lines it stepped on). The
    in-process twin steps its law there too (``Scenario.law_steps``)."""
    return tuple(sorted({round((m.header.stamp_ns - t0_ns) * 1e-9, 6) for m in status
                         if len(m.q_dot_des) > 0}))


def delay_schedule_s(loop_delay: dict[str, Any] | None) -> tuple[tuple[float, float], ...]:
    """``loop_delay_ms(...)["schedule"]`` in seconds, for ``Scenario.command_delay_schedule``
    (empty for None)."""
    if loop_delay is None:
        return ()
    return tuple((float(t), 1e-3 * float(ms)) for t, ms in loop_delay["schedule"])


def _sim_time_of(msgs: dict[str, list[Any]]) -> Any:
    """Log time (ns) -> sim time (ns), through the recorder's receive times of sim/truth."""
    order = np.argsort(msgs["truth_log_ns"], kind="stable")
    log_ns = np.asarray(msgs["truth_log_ns"], dtype=float)[order]
    sim_ns = np.maximum.accumulate(np.array([msgs["truth"][i].header.stamp_ns for i in order],
                                            dtype=float))
    return lambda t: np.interp(t, log_ns, sim_ns)


def feature_latency_ms(msgs: dict[str, list[Any]]) -> dict[str, float] | None:
    """How late (ms of sim time) the line features arrive after the image they come from: each
    vision/lines message's stamp (its image's) against the sim time when the recorder got it
    (through sim/truth's receive times, so a sim that slips does not count as latency; the
    truth's own transport, a few ms, is not counted). The controller, a peer of the recorder
    on the same router, gets them as late. None without lines."""
    if len(msgs["lines"]) < 10 or len(msgs["truth"]) < 2:
        return None
    sim_at = _sim_time_of(msgs)
    lat = (sim_at(np.asarray(msgs["lines_log_ns"], dtype=float))
           - np.array([m.header.stamp_ns for m in msgs["lines"]], dtype=float)) * 1e-6
    return {"median": float(np.median(lat)), "p90": float(np.percentile(lat, 90)),
            "n": len(lat)}


def _held(t_src: np.ndarray, v_src: np.ndarray, t: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(t_src, t, side="right") - 1
    return np.where(idx >= 0, v_src[np.clip(idx, 0, None)], np.nan)


def score_log(path: Path, t_switch: float = 17.0, prefix: str = "",
              duration: float = 25.0, status_clock: str = "auto") -> dict[str, Any]:
    """Test 1's metrics of a log; ``status_clock`` 'sim' (the sim stack: every stamp is sim
    time), 'wall' (hardware in the loop) or 'auto' (from the log's settings records; module
    doc). ``run_settings`` in the result says what the records gave."""
    if status_clock not in ("sim", "wall", "auto"):
        raise ValueError(f"status_clock must be 'sim', 'wall' or 'auto', got {status_clock!r}")
    setup = run_settings(path)
    if status_clock == "auto":
        status_clock = setup["status_clock"]
    else:
        setup["status_clock"] = f"{status_clock} (given)"
    msgs = read_log(path, prefix)
    if not (msgs["truth"] and msgs["status"] and msgs["reference"]):
        raise ValueError(f"{path}: needs sim/truth, controller/status and controller/reference, "
                         f"got {[(k, len(v)) for k, v in msgs.items() if not k.endswith('_log_ns')]}")
    st = sorted((m for m in msgs["status"] if len(m.e_s) > 0), key=lambda m: m.header.stamp_ns)
    t0 = min(m.header.stamp_ns for m in msgs["truth"])
    stamps = np.array([m.header.stamp_ns for m in st], dtype=float)
    if status_clock == "wall":
        stamps = _sim_time_of(msgs)(stamps)
    t = (stamps - t0) * 1e-9
    keep = np.concatenate([[True], np.diff(t) > 0])
    n = max(len(m.e_s) for m in st)
    E = np.full((len(st), n), np.nan)
    for i, m in enumerate(st):
        E[i, : len(m.e_s)] = m.e_s
    tr = sorted(msgs["truth"], key=lambda m: m.header.stamp_ns)
    t_tr = np.array([m.header.stamp_ns - t0 for m in tr], dtype=float) * 1e-9
    f_n = _held(t_tr, np.array([m.normal_force for m in tr]), t)
    rf = sorted(msgs["reference"], key=lambda m: m.header.stamp_ns)
    t_rf = np.array([m.header.stamp_ns - t0 for m in rf], dtype=float) * 1e-9
    f_dn = _held(t_rf, np.array([m.f_dn for m in rf]), t)
    ok = keep & np.isfinite(f_n) & np.isfinite(f_dn) & (t <= duration)
    res = met.test1_metrics(t[ok], E[ok], f_n[ok], f_dn[ok], t_switch=t_switch)
    res.update(_phases(t[ok], E[ok], f_dn[ok], t_switch))
    safety = _safety_trips(msgs["safety"])
    res["acceptance"] = _acceptance(res, safety)
    last = tr[-1]
    return {"log": str(path), "plant": {"dynamics": last.dynamics or "unknown",
                                        "basis": last.basis or "the preset's"},
            "samples": int(ok.sum()), "duration_s": float(t[ok][-1]), **res, "safety": safety,
            "loop_delay_ms": loop_delay_ms(msgs["arm_cmd"], msgs["arm_state"], t0_ns=t0),
            "force_loop_delay_ms": (force_loop_delay_ms(msgs["status"], msgs["wrench"], t0)
                                    if status_clock == "sim" else None),
            "law_steps": len(law_steps_s(msgs["status"], t0)),
            "feature_latency_ms": (feature_latency_ms(msgs) if status_clock == "sim"
                                   else None), "run_settings": setup}


def _phases(t: np.ndarray, E: np.ndarray, f_dn: np.ndarray, t_switch: float,
            window_s: float = 2.0) -> dict[str, float]:
    """The set-point (mean f_dn) and the largest ||e_s|| over the windows of
    :func:`tdacm.metrics.test1_metrics`: the last ``window_s`` before the switch and the end."""
    with np.errstate(invalid="ignore"):
        n = np.sqrt(np.nansum(E**2, axis=1))
    out = {}
    for tag, (a, b) in {"before": (t_switch - window_s, t_switch),
                        "after": (t[-1] - window_s, t[-1] + 1e-9)}.items():
        w = met.window(t, a, b)
        if not np.any(w):  # a run that ends before the switch: nothing to score there
            raise ValueError(f"the run's samples end at {t[-1]:.1f} s, before the window "
                             f"[{a:.1f}, {b:.1f}] s {tag} the set-point switch at {t_switch:g} s: "
                             "too short to score (run it longer, or pass --t-switch)")
        out[f"f_dn_{tag}_N"] = float(np.mean(f_dn[w]))
        out[f"e_s_norm_max_{tag}"] = float(np.max(n[w]))
    return out


def _safety_trips(states: list[Any]) -> dict[str, Any]:
    """What the supervisor did during the run: every entry into a level other than OK after
    it first said OK (the start-up hold is not a trip), with its reasons."""
    trips: list[dict[str, Any]] = []
    seen_ok, prev = False, None
    for m in sorted(states, key=lambda m: m.header.stamp_ns):
        if m.level == safety_pb2.SafetyState.OK:
            seen_ok = True
        elif seen_ok and prev == safety_pb2.SafetyState.OK:
            trips.append({"stamp_ns": int(m.header.stamp_ns),
                          "level": safety_pb2.SafetyState.Level.Name(m.level),
                          "reasons": list(m.reasons)})
        prev = m.level
    return {"states": len(states), "ever_ok": seen_ok, "trips": trips}


def _acceptance(res: dict[str, Any], safety: dict[str, Any]) -> dict[str, Any]:
    """The issue's bar on a scored run (:data:`FORCE_TOL`, :data:`E_S_MAX`)."""
    force = all(res[f"force_rel_error_{p}"] <= FORCE_TOL for p in ("before", "after"))
    vision = all(res[f"e_s_norm_{p}"] <= E_S_MAX for p in ("before", "after"))
    calm = safety["states"] > 0 and safety["ever_ok"] and not safety["trips"]
    return {"force_within_5pct": force, "e_s_mean_within_0.01": vision, "no_safety_trip": calm,
            "pass": force and vision and calm}


def compare_with(scored: dict[str, Any], inproc: dict[str, Any]) -> dict[str, float]:
    """Relative differences of the distributed numbers to ``experiment square``'s (case1)."""
    r = inproc["results"]["case1"]
    ref = {
        "f_n_before_N": r["steady_before_switch"]["f_n_mean_N"],
        "f_n_after_N": r["steady_after_switch"]["f_n_mean_N"],
        "vision_rmse_time": r["metrics"]["vision_norm"]["time"]["RMSE"],
        "force_rmse_time_N": r["metrics"]["force"]["time"]["RMSE"],
        "impact_peak_N": r["impact_peak_force_N"],
    }
    return {k: abs(scored[k] - v) / abs(v) for k, v in ref.items()
            if v and scored.get(k) is not None}
