"""``tdacm experiment compare --plant full``: Test 3 on the full dynamics, the three laws over the
ideal compare's 20 seeded initial conditions, every (law, IC) run on a local process pool; the
rows, the per-law statistics and the text summary. The ideal-plant compare is
:func:`services.experiments.run.experiment_compare`."""

from __future__ import annotations

import json
import logging
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from services.experiments.run import LABELS, _ic, _row, _write
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import Scenario

log = logging.getLogger(__name__)

CONTACT_LOST_N = 0.01
"""N: f_n at or below this after the first contact + CONTACT_SETTLE_S counts as a separation."""
CONTACT_SETTLE_S = 0.5
"""s after the first contact before separations are counted (the first impacts may bounce)."""


def full_test3_run(name: str, sc: Scenario, option: bool = True) -> dict[str, Any]:
    """One Test 3 run of ``name`` on the full dynamics (:func:`scn.full_controller`: the gains
    of <law>_full.yaml, projection variant, J_t damped below 0.2, the compliant-plant option
    unless ``option`` is False; the law on the tendon drive's bending strains): the Test 3
    metrics (:func:`_row`), max ||e_s||, the time separated from the wall after the first
    contact and the wall time (s). Module level so that a process pool can run it."""
    from tdacm.experiments.compliant import TENDON_STRAINS, run_model

    t0 = time.perf_counter()
    tr = run_model(scn.full_controller(name, option=option), sc, dynamics="full",
                   strains=TENDON_STRAINS)
    wall = time.perf_counter() - t0
    row = _row(scn.summarize(tr))
    t_c = row["first_contact_s"]
    sep = 0.0 if t_c is None else float(
        np.sum((tr.t >= t_c + CONTACT_SETTLE_S) & (tr.f_n <= CONTACT_LOST_N)) * sc.dt)
    stop = (float(tr.t[int(np.argmax(~np.isfinite(tr.e_s_norm) | (tr.e_s_norm >= 1.0)))])
            if tr.diverged else None)
    return {"law": name, **_ic(sc), **row, "e_s_norm_max": float(np.nanmax(tr.e_s_norm)),
            "e_s_norm_final": float(tr.e_s_norm[-1]), "f_n_final_N": float(tr.f_n[-1]),
            "separated_s": sep, "stopped_at_s": stop,
            "above_chain_limit": bool(row["peak_contact_force_N"] > scn.SEED_CHAIN_LIMIT_N),
            "wall_s": wall}


FULL_STATS = {
    "vision_rmse_time": ("vision", "time", "RMSE"), "vision_std_time": ("vision", "time", "STD"),
    "vision_itae_time": ("vision", "time", "ITAE"), "vision_iae_time": ("vision", "time", "IAE"),
    "force_rmse_time_N": ("force", "time", "RMSE"), "force_std_time_N": ("force", "time", "STD"),
    "force_itae_time": ("force", "time", "ITAE"), "force_iae_time": ("force", "time", "IAE"),
    "vision_rmse_samples": ("vision", "samples", "RMSE"),
    "force_rmse_samples_N": ("force", "samples", "RMSE"),
}
"""Test 3 metrics summarised over the initial conditions: key -> path in a run's row."""


def summarize_full_runs(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per law: [mean, std] (population std, as the ideal plant's random-IC row) of the Test 3
    metrics (FULL_STATS), peak and first-impact f_n, max ||e_s|| and control effort, over the
    runs that did not diverge, and the counts: runs, diverged (view lost: ||e_s|| > 1 or a
    failed step), runs separated from the wall after the first contact, runs above the chain
    limit."""
    out: dict[str, Any] = {}
    for name in scn.CONTROLLERS:
        rs = [r for r in rows if r["law"] == name]
        if not rs:
            continue
        ok = [r for r in rs if not r["diverged"]]
        vals: dict[str, list[float]] = {k: [r[a][b][c] for r in ok]
                                        for k, (a, b, c) in FULL_STATS.items()}
        for k in ("peak_contact_force_N", "impact_peak_force_N", "e_s_norm_max", "separated_s"):
            vals[k] = [float(r[k]) for r in ok if r[k] is not None]
        vals["control_effort_int_sq"] = [r["control_effort"]["int_sq_time"] for r in ok]
        out[name] = {
            "n": len(rs), "n_finite": len(ok),
            "diverged": sum(bool(r["diverged"]) for r in rs),
            "diverged_ics": [r["name"] for r in rs if r["diverged"]],
            "separated": sum(r["separated_s"] > 0.0 for r in rs),
            "above_chain_limit": sum(bool(r["above_chain_limit"]) for r in rs),
            **{k: ([float(np.mean(v)), float(np.std(v))] if v else None)
               for k, v in vals.items()},
        }
    return out


def _gains_record(law: str) -> dict[str, Any]:
    """The gains a full-dynamics run of ``law`` uses, as metrics.json records them: k_e_hat
    (N/m) and the tuned gains of <law>_full.yaml (:func:`scn.full_gains`)."""
    f = scn.full_gains(law)
    return {"k_e_hat": f.k_e_hat, "gains": dict(f.gains)}


def experiment_compare_full(out: Path, n_random: int = 20, workers: int | None = None,
                            duration: float = 5.0, laws: tuple[str, ...] = scn.CONTROLLERS,
                            option: bool = True) -> dict[str, Any]:
    """Test 3 on the full dynamics (:func:`scn.test3_full`: the sinusoid between 0.2 N and
    0.75 x the seed rod's chain limit): ``laws`` with their full-dynamics gains
    (:func:`_gains_record`) and the law option over the same ``n_random`` seeded initial
    conditions as the ideal plant's compare
    (:func:`scn.random_ic_scenarios`), every (law, IC) run on a local process pool of
    ``workers`` processes (None: the CPU count). Writes metrics.json (every run's row, the
    per-law mean +- std, the ICs, the wall time of the batch) and runs.jsonl as runs finish."""
    from tdacm.experiments.compliant import TENDON_STRAINS

    base = scn.test3_full(duration=duration)
    ics = scn.random_ic_scenarios(base, n_random)
    jobs = [(name, sc) for sc in ics for name in laws]  # IC-major: a partial batch stays even
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "runs.jsonl"
    partial.write_text("")
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    log.info("test3 full: %d runs (%d ICs x %s) on %d workers", len(jobs), len(ics),
             ",".join(laws), n_workers)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=n_workers) as pool, \
            tqdm(total=len(jobs), desc="test3 full", unit="run") as bar:
        futs = {pool.submit(full_test3_run, name, sc, option): (name, sc.name)
                for name, sc in jobs}
        for fut in as_completed(futs):
            r = fut.result()
            rows.append(r)
            with partial.open("a") as f:
                f.write(json.dumps(r, default=float) + "\n")
            bar.update(1)
            log.info("test3 full %s %s: diverged %s, vision RMSE %.4f, force RMSE %.3f N, "
                     "peak %.3f N, %.0f s (%d/%d, %.0f s elapsed)", r["law"], r["name"],
                     r["diverged"], r["vision"]["time"]["RMSE"], r["force"]["time"]["RMSE"],
                     r["peak_contact_force_N"], r["wall_s"], len(rows), len(jobs),
                     time.perf_counter() - t0)
    order = {(n, s.name): i for i, (n, s) in enumerate(jobs)}
    rows.sort(key=lambda r: order[(r["law"], r["name"])])
    payload: dict[str, Any] = {
        "experiment": "compare", "plant": "full", "scenario": base.name, "duration_s": duration,
        "force_levels_N": list(base.force_levels or ()),
        "chain_limit_N": scn.SEED_CHAIN_LIMIT_N, "option": option,
        "gains": {n: _gains_record(n) for n in laws},
        "strains": list(TENDON_STRAINS), "workers": n_workers,
        "batch_wall_s": time.perf_counter() - t0,
        "initial_conditions": [_ic(sc) for sc in ics],
        "random_initial_conditions": summarize_full_runs(rows), "runs": rows,
    }
    _write(out, payload)
    return payload


def format_full(payload: dict[str, Any]) -> str:
    """The full-dynamics Test 3 summary as text (mean +- std over the ICs)."""
    lines = [f"Test 3 on the full dynamics ({payload['duration_s']:g} s, f_dn "
             f"{payload['force_levels_N'][0]:.2f}-{payload['force_levels_N'][1]:.3f} N, "
             f"{len(payload['initial_conditions'])} ICs, batch {payload['batch_wall_s']:.0f} s "
             f"on {payload['workers']} workers)"]
    for n, r in payload["random_initial_conditions"].items():
        if r["n_finite"] == 0:
            lines.append(f"{LABELS[n]:9}: all {r['n']} diverged")
            continue
        v, f, p = r["vision_rmse_time"], r["force_rmse_time_N"], r["peak_contact_force_N"]
        lines.append(f"{LABELS[n]:9}: vision RMSE {v[0]:.4f} +- {v[1]:.4f}, force RMSE "
                     f"{f[0]:.3f} +- {f[1]:.3f} N, peak {p[0]:.3f} +- {p[1]:.3f} N, diverged "
                     f"{r['diverged']}/{r['n']}, separated {r['separated']}, above the chain "
                     f"limit {r['above_chain_limit']}")
    return "\n".join(lines)
