"""``tdacm model envelope``: the static critical pushing load of a preset (tdacm.model.envelope).

    tdacm model envelope [--preset seed_probe] [--basis sections8] [--bases constant,sections2,...]
                         [--preload 0.5] [--json] [--validate] [--plot out.png] [--table]

Prints, per strain basis, the critical contact force of the arm alone (UAV clamped) and of the
whole chain (tendons held by the motors, probe lever and contact offset, UAV position and yaw
hold at its inner-loop gains), the converged value (the finest basis), the tendon-null modes
and their critical load, and the ramp-validated onset on the full dynamics. The ramp is slow
(minutes of CPU): ``--validate`` runs it and stores the result in ``docs/envelope/ramp.json``;
without it the stored result is shown with its provenance.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import logging
import math
import subprocess
import time
from pathlib import Path
from typing import Any

log = logging.getLogger("tdacm.cli.envelope")

PRESETS = ("seed", "seed_probe", "experiment")
RAMP_CACHE = Path(__file__).resolve().parents[2] / "docs" / "envelope" / "ramp.json"
DEFAULT_BASES = "constant,sections2,sections3,sections4,sections6,sections8"
RAMP_RATE = 0.03
"""N/s: the validation ramp (slow enough that the onset is within 2 % of a 3x slower one)."""


def add_parser(sub: Any) -> None:
    ev = sub.add_parser("envelope", help="static critical pushing load (capability envelope)")
    ev.add_argument("--preset", default="seed_probe", choices=PRESETS)
    ev.add_argument("--basis", help="one strain basis only (default: the convergence study)")
    ev.add_argument("--bases", default=DEFAULT_BASES,
                    help=f"comma-separated bases of the convergence study ({DEFAULT_BASES})")
    ev.add_argument("--preload", type=float, default=None,
                    help="tendon preload N (default: the sim's drive, TendonDriveParams)")
    ev.add_argument("--json", action="store_true", help="print JSON")
    ev.add_argument("--validate", action="store_true",
                    help="run the slow force ramp on the full dynamics and store it")
    ev.add_argument("--ramp-rate", type=float, default=RAMP_RATE, help="N/s (with --validate)")
    ev.add_argument("--cache", default=str(RAMP_CACHE), help="ramp result file (JSON)")
    ev.add_argument("--ramp-from-static", action="store_true",
                    help="start the ramp from the first static equilibrium, not from touching "
                    "at rest (a UAV whose pitch trim alone pushes near the limit: experiment)")
    ev.add_argument("--plot", help="write the sweeps (probe, E, r, yaw stiffness) to this PNG")
    ev.add_argument("--sweep-basis", default="sections4", help="basis of the --plot sweeps")
    ev.add_argument("--table", action="store_true",
                    help="print a markdown table of every preset (converged basis)")


def _params(preset: str):  # -> SimParams
    from tdacm.model.params import SimParams

    return SimParams.preset(preset)


def _crit(c: Any) -> dict[str, Any]:
    return {"f_cr_N": _num(c.f_cr), "kind": c.kind, "push_N": _num(c.P_cr),
            "mode": c.mode, "f_null_N": _num(c.f_null), "null_share": _num(c.null_share),
            "bracket_N": [_num(c.bracket[0]), _num(c.bracket[1])]}


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 4)


def study(preset: str, bases: list[str], preload: float) -> dict[str, Any]:
    """The convergence study of one preset (pure numerics from tdacm.model.envelope)."""
    from tdacm.errors import NumericalError
    from tdacm.model.envelope import StaticChain, critical_load, describe_null_space

    p = _params(preset)
    rows = []

    def solved(system: str, b: str) -> dict[str, Any]:
        try:
            return _crit(critical_load(p, system, basis=b, preload=preload))  # type: ignore[arg-type]
        except NumericalError as e:  # reported, not hidden: the row says why
            log.warning("%s %s %s: %s", preset, system, b, e)
            return {"f_cr_N": None, "kind": f"not solved ({e})", "push_N": None, "mode": {},
                    "f_null_N": None, "null_share": None, "bracket_N": [None, None]}

    for b in bases:
        t0 = time.perf_counter()
        arm, chain = solved("arm", b), solved("chain", b)
        ch = StaticChain(p.with_basis(b), "chain", preload=preload)
        rows.append({"basis": b, "n_q": ch.n_q, "arm": arm, "chain": chain,
                     "tendon_null": describe_null_space(ch.S),
                     "solve_s": round(time.perf_counter() - t0, 2)})
    last = rows[-1]
    prev = rows[-2] if len(rows) > 1 else None

    def change(key: str) -> float | None:
        if prev is None:
            return None
        a, b = prev[key]["f_cr_N"], last[key]["f_cr_N"]
        return None if a is None or b is None else round(abs(b - a) / b, 4)

    il = p.uav.inner_loop
    m_est = il.mass_estimate if il.mass_estimate is not None else p.uav.mass + p.arm.mass
    return {
        "preset": preset, "preload_N": preload,
        "yaw_stiffness_Nm_per_rad": round(il.yaw_bandwidth**2 * p.uav.inertia[2], 4),
        "position_stiffness_N_per_m": round(m_est * il.vel_integral, 4),
        "contact_offset_m": list(p.wall.contact_offset),
        "rows": rows,
        "converged": {"basis": last["basis"], "chain_N": last["chain"]["f_cr_N"],
                      "arm_N": last["arm"]["f_cr_N"], "chain_change_from_previous": change(
                          "chain"), "arm_change_from_previous": change("arm"),
                      "chain_kind": last["chain"]["kind"], "chain_mode": last["chain"]["mode"]},
        "tendon_null_modes": {"basis": last["basis"], "by_strain": last["tendon_null"],
                              "arm_f_null_N": last["arm"]["f_null_N"],
                              "chain_f_null_N": last["chain"]["f_null_N"]},
    }


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def validate(preset: str, basis: str, preload: float, rate: float, static_chain: float | None,
             cache: Path, from_static: bool = False) -> dict[str, Any]:
    """Run the ramp on the full dynamics and store it in the cache file."""
    from tdacm.model.envelope_ramp import ramp_onset

    if preload != _default_preload():
        raise ValueError("the ramp runs the sim's tendon drive: --validate needs the default "
                         "--preload")
    t0 = time.perf_counter()
    f_max = 1.6 * static_chain if static_chain else 3.0
    start = None
    if from_static:  # from the continuation's first static equilibrium, already pushing
        from tdacm.model.envelope import StaticChain, _first

        start = _first(StaticChain(_params(preset).with_basis(basis), "chain",
                                   preload=preload), 0.05)
    r = ramp_onset(_params(preset), basis=basis, rate=rate, f_max=f_max, start=start,
                   kick=0.005 if start is not None else 0.02)
    rec = {"preset": preset, "basis": basis, "rate_N_per_s": rate,
           "start": ("touching at rest" if start is None else
                     f"static equilibrium at f_n = {start.f_n:.3f} N (push {start.P:g} N)"),
           "f_onset_N": _num(r.f_onset), "t_onset_s": _num(r.t_onset),
           "simulated_s": r.duration, "static_chain_N": static_chain,
           "relative_difference": (None if static_chain is None or not math.isfinite(r.f_onset)
                                   else round((r.f_onset - static_chain) / static_chain, 4)),
           "provenance": {"commit": _git_commit(),
                          "utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
                          "command": f"tdacm model envelope --preset {preset} --basis {basis} "
                                     f"--validate --ramp-rate {rate}"
                                     + (" --ramp-from-static" if from_static else ""),
                          "wall_s": round(time.perf_counter() - t0, 1)},
           "trace_every_s": 0.5,
           "trace": [[round(x, 4) for x in row] for row in r.trace[::25]]}
    data = json.loads(cache.read_text()) if cache.exists() else {}
    data.setdefault(preset, {})[f"{basis}@{rate:g}"] = rec
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(data, indent=1) + "\n")
    return rec


def cached(preset: str, cache: Path) -> dict[str, Any] | None:
    if not cache.exists():
        return None
    try:
        data = json.loads(cache.read_text())
    except json.JSONDecodeError as e:
        log.warning("ramp cache %s unreadable: %s", cache, e)
        return None
    entry = data.get(preset)
    if not entry:
        return None
    return {k: {kk: vv for kk, vv in v.items() if kk != "trace"} for k, v in entry.items()}


def _default_preload() -> float:
    from tdacm.actuators import TendonDriveParams

    return TendonDriveParams().preload


def _fmt(x: float | None) -> str:
    return "  none" if x is None else f"{x:6.3f}"


def human(out: dict[str, Any]) -> str:
    lines = [f"capability envelope of preset {out['preset']!r}: static critical contact force "
             f"f_cr (N)",
             f"  tendon preload {out['preload_N']} N, UAV yaw hold k_R = "
             f"{out['yaw_stiffness_Nm_per_rad']} N m/rad, position hold "
             f"{out['position_stiffness_N_per_m']} N/m, contact offset in tip "
             f"{out['contact_offset_m']} m",
             "",
             f"  {'basis':<11} {'n_q':>3}  {'arm':>6}  {'chain':>6}  {'kind':<11} "
             f"{'f_null arm':>10} {'chain':>6}  chain mode (largest shares)"]
    for r in out["rows"]:
        mode = ", ".join(f"{k} {v:+.2f}" for k, v in list(r["chain"]["mode"].items())[:3])
        lines.append(f"  {r['basis']:<11} {r['n_q']:>3}  {_fmt(r['arm']['f_cr_N'])}  "
                     f"{_fmt(r['chain']['f_cr_N'])}  {r['chain']['kind']:<11} "
                     f"{_fmt(r['arm']['f_null_N']):>10} {_fmt(r['chain']['f_null_N'])}  {mode}")
    c = out["converged"]
    ch = c["chain_change_from_previous"]
    lines += ["", f"  converged ({c['basis']}): chain {_fmt(c['chain_N'])} N, arm alone "
              f"{_fmt(c['arm_N'])} N" + ("" if ch is None else
                                         f" (chain {100 * ch:.1f} % from the previous basis)")]
    t = out["tendon_null_modes"]
    dims = ", ".join(f"{k} {v}" for k, v in t["by_strain"].items() if v)
    lines.append(f"  tendon-null modes ({t['basis']}): {dims}; with rigid tendons the arm "
                 f"buckles at {_fmt(t['arm_f_null_N'])} N, the chain at "
                 f"{_fmt(t['chain_f_null_N'])} N")
    ramp = out.get("ramp")
    if not ramp:
        lines.append("  ramp validation: none stored (run with --validate)")
    else:
        for r in ramp.values():
            pv = r["provenance"]
            rel = r.get("relative_difference")
            lines.append(f"  ramp on the full dynamics ({r['basis']}, {r['rate_N_per_s']} N/s): onset "
                         f"{_fmt(r['f_onset_N'])} N vs static {_fmt(r['static_chain_N'])} N"
                         + ("" if rel is None else f" ({100 * rel:+.1f} %)")
                         + f"; {pv['utc']}, commit {pv['commit']}, {pv['wall_s']} s CPU")
    return "\n".join(lines)


def sweep_plot(preset: str, basis: str, preload: float, path: Path) -> dict[str, Any]:
    """Critical loads against probe length, E, r and yaw stiffness (one parameter at a time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from tdacm.model.envelope import critical_load

    p = _params(preset)
    co = np.asarray(p.wall.contact_offset, dtype=float)
    T = p.T_tip_cam.matrix()
    il = p.uav.inner_loop
    Jz = p.uav.inertia[2]
    probe0 = float(co[0] - T[0, 3])  # the probe beyond the camera, along the tip x
    sweeps: dict[str, tuple[str, list[float], Any]] = {
        "probe": ("probe length beyond the camera (m)",
                  [0.1, 0.2, probe0, 0.45],
                  lambda v: p.updated(wall={"contact_offset": (float(T[0, 3] + v), co[1],
                                                               co[2])})),
        "young": ("backbone Young's modulus E (GPa)", [25.0, 50.0, 100.0, 207.0],
                  lambda v: p.updated(arm={"young": v * 1e9})),
        "radius": ("backbone radius r (mm)", [0.8, 0.9, 1.0, 1.2],
                   lambda v: p.updated(arm={"radius": v * 1e-3})),
        "yaw": ("UAV yaw hold k_R = w_yaw^2 J_z (N m/rad)", [1.0, 2.56, 6.0, 12.0],
                lambda v: p.model_copy(update={"uav": p.uav.model_copy(update={
                    "inner_loop": il.model_copy(update={"yaw_bandwidth": math.sqrt(v / Jz)})})})),
    }
    res: dict[str, Any] = {}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, (key, (label, vals, make)) in zip(axes.flat, sweeps.items(), strict=True):
        arm, chain = [], []
        for v in vals:
            q = make(v)
            arm.append(critical_load(q, "arm", basis=basis, preload=preload,
                                     null_modes=False).f_cr)
            chain.append(critical_load(q, "chain", basis=basis, preload=preload,
                                       null_modes=False).f_cr)
            log.info("%s = %g: arm %.3f N, chain %.3f N", key, v, arm[-1], chain[-1])
        res[key] = {"values": vals, "arm_N": [_num(a) for a in arm],
                    "chain_N": [_num(c) for c in chain]}
        ax.plot(vals, chain, "o-", label="chain (UAV hold + arm + tendons + probe)")
        ax.plot(vals, arm, "s--", label="arm alone (UAV clamped)")
        ax.set_xlabel(label)
        ax.set_ylabel("critical contact force f_cr (N)")
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"Static critical pushing load, preset {preset}, basis {basis}, tendon "
                 f"preload {preload} N")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return res


def table(bases: list[str], preload: float) -> tuple[str, dict[str, Any]]:
    rows, data = [], {}
    for preset in PRESETS:
        out = study(preset, bases, preload)
        data[preset] = out
        c = out["converged"]
        rows.append(f"| {preset} | {c['basis']} | {_fmt(c['arm_N'])} | {_fmt(c['chain_N'])} | "
                    f"{c['chain_kind']} | {_fmt(out['tendon_null_modes']['chain_f_null_N'])} |")
    head = ("| preset | basis | arm alone f_cr (N) | chain f_cr (N) | chain mode | "
            "chain, rigid tendons (N) |\n|---|---|---|---|---|---|")
    return head + "\n" + "\n".join(rows), data


def cmd_envelope(args: argparse.Namespace) -> int:
    preload = args.preload if args.preload is not None else _default_preload()
    bases = [args.basis] if args.basis else [b for b in args.bases.split(",") if b]
    cache = Path(args.cache)
    if args.table:
        md, data = table(bases, preload)
        print(json.dumps(data, indent=1) if args.json else md)
        return 0
    out = study(args.preset, bases, preload)
    if args.validate:
        c = out["converged"]
        validate(args.preset, c["basis"], preload, args.ramp_rate, c["chain_N"], cache,
                 args.ramp_from_static)
    out["ramp"] = cached(args.preset, cache)
    if args.plot:
        out["sweeps"] = sweep_plot(args.preset, args.sweep_basis, preload, Path(args.plot))
        out["plot"] = args.plot
    print(json.dumps(out, indent=1) if args.json else human(out))
    return 0
