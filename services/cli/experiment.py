"""``tdacm experiment square|infinity|compare|extractors|tune|score``: the paper's experiments in
process (same controller code as the service), writing metrics.json, figures and an MCAP log."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any


def _common(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--out", type=Path, default=Path(default_out), help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-mcap", action="store_true", help="skip the MCAP log")
    p.add_argument("--gains", type=Path, default=None,
                   help="a tuning run's tuned_gains.json or folder of <law>_<plant>.yaml "
                   "(default: the shipped tdacm/control/gains/<law>_ideal.yaml)")
    p.add_argument("--log-level", default="WARNING")


def _add_tests(sub: Any) -> None:
    """square (Test 1) and infinity (Test 2)."""
    for name, dur in (("square", 25.0), ("infinity", 25.0)):
        p = sub.add_parser(name, help=f"Test {'1' if name == 'square' else '2'}")
        _common(p, f"runs/{name}")
        p.add_argument("--duration", type=float, default=dur, help="s (reduced for smoke runs)")
        p.add_argument("--law", choices=["proposed", "pd_pi", "cismc"], default="proposed")
        p.add_argument("--printed", action="store_true",
                       help="the law exactly as printed (default: the projection variant)")
        if name == "square":
            p.add_argument("--plant", choices=["ideal", "kinematic", "full"], default="ideal",
                           help="ideal camera + probe, or the sim's UAV + arm model, kinematic "
                           "(the paper's) or with its full dynamics")
            p.add_argument("--feature-rate", type=float, default=None,
                           help="Hz of the line features (default: every 1 ms step)")
            p.add_argument("--feature-latency", type=float, default=0.0, help="s")
            p.add_argument("--command-delay", type=float, default=0.0,
                           help="s of dead time from controller to plant (a stack's loop delay)")
            p.add_argument("--closing-speed-max", type=float, default=0.0,
                           help="m/s cap on the speed closing on the wall (0: the law as printed)")

def _add_compare(sub: Any) -> None:
    """compare (Test 3): the paper's table, robustness, random ICs; or the full dynamics."""
    p = sub.add_parser("compare", help="Test 3: the paper's table, robustness, random ICs")
    _common(p, "runs/compare")
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--no-robustness", action="store_true")
    p.add_argument("--random-ics", type=int, default=20)
    p.add_argument("--plant", choices=("ideal", "full"), default="ideal",
                   help="ideal: the paper's table, robustness and random ICs on the ideal "
                   "plant; full: the three laws (tdacm/control/gains/<law>_full.yaml, the "
                   "compliant-plant option) over "
                   "the same random ICs on the full dynamics, Test 3 at 0.2-0.83 N")
    p.add_argument("--workers", type=int, default=None,
                   help="--plant full: processes of the local pool (default: the CPU count)")
    p.add_argument("--laws", nargs="+", choices=("pd_pi", "cismc", "proposed"),
                   default=["pd_pi", "cismc", "proposed"], help="--plant full: laws to run")

def _add_tune(sub: Any) -> None:
    """tune: the equal automated tuning of the three laws."""
    p = sub.add_parser("tune", help="equal automated tuning of the three controllers")
    p.add_argument("--out", type=Path, default=Path("runs/tune"))
    p.add_argument("--budget", type=int, default=60, help="closed-loop runs per controller")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=3.0, help="tuning scenario length (s)")
    p.add_argument("--projection", action="store_true", help="tune the projection variant")
    p.add_argument("--install", action="store_true",
                   help="also write the shipped tdacm/control/gains/<law>_<plant>.yaml")
    p.add_argument("--plant", choices=("ideal", "full"), default="ideal",
                   help="ideal velocity plant, or the UAV + compliant arm + tendon motors (the "
                   "law option on; the full-dynamics tuning scenario)")
    p.add_argument("--workers", type=int, default=1,
                   help="local processes running trials (1: in process)")
    p.add_argument("--dask", metavar="ADDR", default=None,
                   help="run the trials on this Dask scheduler (tcp://host:port) instead")
    p.add_argument("--batch", type=int, default=4,
                   help="trials asked and told together (the result depends on it, not on "
                   "--workers or --dask)")
    p.add_argument("--max-budget", type=int, default=None,
                   help="past --budget, go on until the 2 %% rule holds, up to this many")
    p.add_argument("--laws", default=",".join(("pd_pi", "cismc", "proposed")),
                   help="comma-separated controllers to tune")
    p.add_argument("--n-startup", type=int, default=8,
                   help="trials (the hand-set one among them) before TPE models the rest")
    p.add_argument("--log-level", default="WARNING")

def _add_score(sub: Any) -> None:
    """score: a recorded run scored like Test 1 in process."""
    p = sub.add_parser("score", help="score a recorded run (MCAP) like Test 1 in process")
    p.add_argument("log", type=Path)
    p.add_argument("--t-switch", type=float, default=17.0)
    p.add_argument("--duration", type=float, default=25.0, help="s of the log scored (Test 1)")
    p.add_argument("--twin", type=Path, default=None, metavar="DIR",
                   help="also run the in-process twin of deploy/sim.yaml (Test 1 case 1 on the "
                   "kinematic model, 30 Hz features as late as the log's, the law stepping "
                   "where the log's did, commands late by the force loop's lag in each 1 s "
                   "window, the controller's 5 mm/s closing-speed cap and delay "
                   "compensation), write it to DIR and compare")
    p.add_argument("--prefix", default="", help="only topics starting with this (tdacm/acm1/)")
    p.add_argument("--status-clock", choices=("auto", "sim", "wall"), default="auto",
                   help="wall: the controller ran on device stamps (deploy/hil.yaml); its "
                   "status is put on sim time through the recorder's receive times of "
                   "sim/truth. auto: from the log's settings records (wall when it records "
                   "a device service), sim for a log without them")
    p.add_argument("--compare", type=Path, default=None,
                   help="metrics.json of `tdacm experiment square` to compare with")
    p.add_argument("--log-level", default="WARNING")

def _add_extractors(sub: Any) -> None:
    """extractors: Test 3 with ideal features and image extractors."""
    p = sub.add_parser("extractors", help="Test 3 with ideal features and image extractors")
    _common(p, "runs/extractors")
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--extractors", nargs="+", default=["ideal", "lsd", "learned", "apriltag"])

def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tdacm experiment", description=__doc__)
    sub = ap.add_subparsers(dest="which", required=True)
    for add in (_add_tests, _add_compare, _add_tune, _add_score, _add_extractors):
        add(sub)
    return ap


def _tests(args: argparse.Namespace) -> int:
    from services.experiments import run as ex

    extra = ({"plant": args.plant, "feature_rate": args.feature_rate,
              "feature_latency": args.feature_latency, "command_delay": args.command_delay,
              "closing_speed_max": args.closing_speed_max}
             if args.which == "square" else {})
    fn = ex.experiment_square if args.which == "square" else ex.experiment_infinity
    res = fn(args.out, args.duration, args.law, not args.printed, not args.no_figures,
             not args.no_mcap, args.gains, **extra)
    print(json.dumps({"experiment": args.which, "out": str(args.out),
                      "results": res["results"]}, indent=1, default=float))
    return 0


def _tune(args: argparse.Namespace) -> int:
    from services.experiments import run as ex

    res = ex.experiment_tune(args.out, args.budget, args.seed, args.duration,
                             args.projection, args.install, args.plant, args.workers,
                             args.dask, args.batch, args.max_budget,
                             tuple(x for x in args.laws.split(",") if x),
                             args.n_startup)
    print(json.dumps({k: {kk: v[kk] for kk in ("best_cost", "default_cost", "best_gains",
                                               "trials", "convergence")}
                      for k, v in res["controllers"].items()}, indent=1))
    return 0


def _compare(args: argparse.Namespace) -> int:
    if args.plant == "full":
        from services.experiments.compare_full import experiment_compare_full, format_full

        res = experiment_compare_full(args.out, args.random_ics, args.workers, args.duration,
                                      tuple(args.laws))
        print(format_full(res))
        print(f"\nwritten: {args.out / 'metrics.json'}")
        return 0
    from services.experiments import run as ex

    res = ex.experiment_compare(args.out, not args.no_robustness, args.random_ics,
                                not args.no_figures, not args.no_mcap, args.gains,
                                args.duration)
    print(res["table_samples"])
    print()
    print(res["table_time"])
    print()
    print(res["table_projection_time"].replace("Test 3", "Test 3, projection variant"))
    rob = ex.format_robustness(res)
    if rob:
        print()
        print(rob)
    print(f"\nwritten: {args.out / 'metrics.json'}")
    return 0


def _score(args: argparse.Namespace) -> int:
    from services.experiments.score import compare_with, score_log

    try:
        res = score_log(args.log, args.t_switch, args.prefix, args.duration,
                        args.status_clock)
    except ValueError as exc:
        print(f"tdacm experiment score: {exc}", file=sys.stderr)
        return 2
    if args.compare is not None:
        res["relative_difference_to_in_process"] = compare_with(
            res, json.loads(args.compare.read_text()))
    if args.twin is not None:
        from services.controller.service import KINEMATIC_CLOSING_SPEED_MAX, ControllerSettings
        from services.experiments.run import experiment_twin
        from services.experiments.score import delay_schedule_s, law_steps_s, read_log

        # the force loop's lag and the law's steps, as the stack ran (docs/control.md, 10)
        lag = res["force_loop_delay_ms"] or res["loop_delay_ms"]
        delay = (lag or {"median": 0.0})["median"] * 1e-3
        latency = (res["feature_latency_ms"] or {"median": 50.0})["median"] * 1e-3
        # the controller's recorded settings where the log has them, else the defaults
        ctl = res["run_settings"]["controller"] or {}
        fields = ControllerSettings.model_fields
        comp = ctl.get("delay_compensation_s", fields["delay_compensation_s"].default)
        cap = ctl.get("closing_speed_max") or KINEMATIC_CLOSING_SPEED_MAX
        msgs = read_log(args.log, args.prefix)
        t0 = min(m.header.stamp_ns for m in msgs["truth"])
        twin = experiment_twin(args.twin, delay, cap, args.duration, comp,
                               latency, delay_schedule_s(lag),
                               law_steps_s(msgs["status"], t0) if res["force_loop_delay_ms"]
                               else ())
        res["relative_difference_to_twin"] = compare_with(res, twin)
    print(json.dumps(res, indent=1, default=float))
    return 0


def _extractors(args: argparse.Namespace) -> int:
    from services.experiments.extractors import experiment_extractors

    res = experiment_extractors(args.out, args.extractors, args.duration,
                                not args.no_figures, args.gains)
    print(json.dumps(res["summary"], indent=1, default=float))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.WARNING))
    run = {"square": _tests, "infinity": _tests, "tune": _tune, "compare": _compare,
           "score": _score, "extractors": _extractors}[args.which]
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
