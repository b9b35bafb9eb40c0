"""``tdacm model``: statics of the arm and dynamic scenarios of the coupled UAV + arm + wall.

    tdacm model static [--preset seed|experiment] [--config F.yaml] [--basis quadratic]
                       [--tip-force FX FY FZ] [--tip-moment MX MY MZ] [--follower]
                       [--tendon-tension T1 T2 T3 T4] [--gravity]
        prints JSON: tip position/rotation in arm_base, q, residual
    tdacm model simulate [--preset ...] [--basis ...] [--duration 2] [--dt 0.001]
                       [--v-cmd VX VY VZ] [--yaw-rate R] [--tendon-tension ...]
                       [--uav-start X Y Z] [--yaw Y] [--fixed-base] [--no-wall]
                       [--every N] [--out traj.npz | traj.csv]
        writes the trajectory and prints a JSON summary
    tdacm model envelope [--preset seed_probe] [--basis B] [--json] [--validate] [--plot P]
                       [--table]
        the static critical pushing load of the arm and the chain (services/cli/envelope.py)
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("tdacm.cli.model")


def _params(args: argparse.Namespace):  # -> SimParams
    from tdacm.model.params import SimParams

    p = SimParams.from_yaml(args.config) if args.config else SimParams.preset(args.preset)
    if args.basis:
        p = p.with_basis(args.basis)
    return p


def _common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--preset", default="seed", choices=["seed", "experiment"])
    ap.add_argument("--config", help="a SimParams YAML file (overrides --preset)")
    ap.add_argument("--basis", help="constant | sectionsN | linear | quadratic | quadraticN ...")
    ap.add_argument("--tendon-tension", nargs=4, type=float, metavar="T", default=[0.0] * 4,
                    help="tendon tensions (N), T1 at +y, T2 +z, T3 -y, T4 -z")


def _rpy(R: np.ndarray) -> list[float]:
    from tdacm.quat import R_to_rpy

    return [float(x) for x in R_to_rpy(R)]


def cmd_static(args: argparse.Namespace) -> int:
    from tdacm.model.statics import solve_statics
    from tdacm.model.system import CoupledSystem
    from tdacm.quat import R_to_quat

    p = _params(args)
    S = CoupledSystem(p, fixed_base=True)
    W = np.concatenate([np.asarray(args.tip_moment, float), np.asarray(args.tip_force, float)])
    t0 = time.perf_counter()
    r = solve_statics(S, tensions=args.tendon_tension, W_tip=W,
                      wrench_frame="tip" if args.follower else "world",
                      gravity=args.gravity, contact=False)
    T = r.T_base_tip
    out = {
        "preset": args.config or args.preset,
        "basis": args.basis or "preset",
        "frame": "arm_base (x along the unloaded arm, z up when mounted level)",
        "tip_position_m": [float(x) for x in T[:3, 3]],
        "tip_rotation": [[float(x) for x in row] for row in T[:3, :3]],
        "tip_quat_xyzw": [float(x) for x in R_to_quat(T[:3, :3])],
        "tip_rpy_rad": _rpy(T[:3, :3]),
        "q": {lab: float(v) for lab, v in zip(S.labels, r.q, strict=True)},
        "residual": r.residual,
        "iterations": r.iterations,
        "tensions_N": [float(x) for x in r.tensions],
        "solve_s": time.perf_counter() - t0,
    }
    print(json.dumps(out, indent=2))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from tdacm.model.system import CoupledSystem, Inputs

    p = _params(args)
    if args.no_wall:
        p = p.updated(wall={"enabled": False})
    dt = args.dt if args.dt else p.dt
    S = CoupledSystem(p, fixed_base=args.fixed_base)
    s = S.initial_state(p_w_uav=args.uav_start, yaw=args.yaw)
    u = Inputs(v_w_cmd=np.asarray(args.v_cmd, float), yaw_rate_cmd=args.yaw_rate,
               arm_values=np.asarray(args.tendon_tension, float))  # not protobuf: argv
    n = round(args.duration / dt)
    rec: dict[str, list] = {k: [] for k in ("t", "p_w_uav", "quat_w_uav", "v_w_uav", "q",
                                            "p_w_tip", "p_w_cam", "f_n", "p", "F_ft")}
    t0 = time.perf_counter()
    for i in tqdm(range(n), desc="simulate", unit="step", file=sys.stderr,
                  disable=not args.progress, mininterval=0.5):
        if i % args.every == 0:
            o = S.observe(s, u)
            rec["t"].append(s.t_ns * 1e-9)
            rec["p_w_uav"].append(np.array(s.p_w_uav))
            rec["quat_w_uav"].append(np.array(s.quat_w_uav))
            rec["v_w_uav"].append(o.T_w_uav[:3, :3] @ s.eta_uav[3:])
            rec["q"].append(np.array(s.q))  # not protobuf: the model state
            rec["p_w_tip"].append(o.T_w_tip[:3, 3])
            rec["p_w_cam"].append(o.T_w_cam[:3, 3])
            rec["f_n"].append(o.f_n)
            rec["p"].append(max(o.p, 0.0) if math.isfinite(o.p) else 0.0)
            rec["F_ft"].append(o.F_ft)
        s = S.step(s, u, dt)
    wall_s = time.perf_counter() - t0
    arrays = {k: np.asarray(v) for k, v in rec.items()}
    arrays["labels"] = np.asarray(S.labels)
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    if out_path.suffix == ".csv":
        cols, names = [], []
        for k, v in arrays.items():
            if k == "labels":
                continue
            v2 = v.reshape(len(v), -1)
            cols.append(v2)
            names += [k] if v2.shape[1] == 1 else [f"{k}_{j}" for j in range(v2.shape[1])]
        np.savetxt(out_path, np.hstack(cols), delimiter=",", header=",".join(names),
                   comments="")
    else:
        np.savez(out_path, **arrays)
    summary = {"out": str(out_path), "steps": n, "dt": dt, "wall_s": wall_s,
               "real_time_factor": n * dt / wall_s if wall_s > 0 else None,
               "final_tip_w": [float(x) for x in arrays["p_w_tip"][-1]],
               "max_f_n": float(arrays["f_n"].max()), "final_f_n": float(arrays["f_n"][-1])}
    print(json.dumps(summary, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tdacm model", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    st = sub.add_parser("static", help="equilibrium of the arm on a fixed base")
    _common(st)
    st.add_argument("--tip-force", nargs=3, type=float, default=[0.0] * 3, metavar="F",
                    help="dead tip force (N) in arm_base axes")
    st.add_argument("--tip-moment", nargs=3, type=float, default=[0.0] * 3, metavar="M",
                    help="tip moment (N m) in arm_base axes (or tip axes with --follower)")
    st.add_argument("--follower", action="store_true", help="the tip wrench is in the tip frame")
    st.add_argument("--gravity", action="store_true", help="include the arm's weight")
    sm = sub.add_parser("simulate", help="dynamic scenario of the coupled model")
    _common(sm)
    sm.add_argument("--duration", type=float, default=2.0, help="s")
    sm.add_argument("--dt", type=float, default=None, help="s (default: the preset's)")
    sm.add_argument("--v-cmd", nargs=3, type=float, default=[0.0, 0.15, 0.0], metavar="V",
                    help="UAV velocity set-point, world m/s (default: toward the wall)")
    sm.add_argument("--yaw-rate", type=float, default=0.0, help="rad/s")
    sm.add_argument("--uav-start", nargs=3, type=float, default=[0.0, -0.6, 1.0], metavar="X")
    sm.add_argument("--yaw", type=float, default=math.pi / 2, help="initial yaw (rad)")
    sm.add_argument("--fixed-base", action="store_true")
    sm.add_argument("--no-wall", action="store_true")
    sm.add_argument("--every", type=int, default=10, help="record every N steps")
    sm.add_argument("--out", default="runs/model_simulate.npz", help=".npz or .csv")
    sm.add_argument("--progress", action="store_true", help="show a progress bar")
    from services.cli import envelope

    envelope.add_parser(sub)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    from tdacm.errors import TdacmError

    try:
        if args.cmd == "envelope":
            return envelope.cmd_envelope(args)
        return cmd_static(args) if args.cmd == "static" else cmd_simulate(args)
    except TdacmError as e:
        print(f"tdacm model: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
