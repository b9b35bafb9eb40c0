"""`tdacm log info FILE [--json]`, `tdacm log export FILE --topic T --csv [-o OUT]` and
`tdacm log export --format rosbag2 FILE OUT/` (a rosbag2 directory, MCAP storage, CDR:
docs/ros2.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.recorder.logtools import export_csv, format_info, info_json, log_info


def _export(a: argparse.Namespace) -> int:
    fmt = "csv" if a.csv else a.format
    if fmt == "rosbag2":
        from services.ros2.rosbag2 import export_rosbag2  # rosbags loads only for this

        out = a.out or a.dest
        if out is None:
            print("tdacm log: --format rosbag2 needs the output directory", file=sys.stderr)
            return 2
        if out.exists():
            print(f"tdacm log: {out} exists already; rosbag2 writes a new directory", file=sys.stderr)
            return 2
        counts = export_rosbag2(
            a.file,
            out,
            namespace=a.namespace,
            world_convention=a.world_convention,
            ros_world=a.ros_world,
        )
        for topic, n in sorted(counts.items()):
            print(f"{n:8d}  {topic}", file=sys.stderr)
        print(f"wrote {out} ({sum(counts.values())} messages)", file=sys.stderr)
        return 0 if counts else 1
    if a.topic is None:
        print("tdacm log: --format csv needs --topic", file=sys.stderr)
        return 2
    out = a.out or a.dest
    if out is None:
        n = export_csv(a.file, a.topic, sys.stdout)
    else:
        with open(out, "w", newline="") as f:
            n = export_csv(a.file, a.topic, f)
    print(f"exported {n} rows of {a.topic}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm log", description="Inspect and export MCAP logs.")
    sub = p.add_subparsers(dest="cmd", required=True)
    pi = sub.add_parser("info", help="topics, counts, rates, gaps and metadata of a log")
    pi.add_argument("file", type=Path)
    pi.add_argument("--json", action="store_true", help="print one JSON object")
    pe = sub.add_parser(
        "export", help="one topic as CSV (flattened fields), or the ROS 2 topics as a rosbag2"
    )
    pe.add_argument("file", type=Path)
    pe.add_argument(
        "dest",
        type=Path,
        nargs="?",
        default=None,
        help="output file (csv) or directory (rosbag2); same as -o",
    )
    pe.add_argument("--format", choices=("csv", "rosbag2"), default="csv")
    pe.add_argument("--topic", help="csv: the topic, e.g. force/wrench")
    pe.add_argument("--csv", action="store_true", help="same as --format csv")
    pe.add_argument(
        "--namespace", default=None, help="rosbag2: ROS namespace of the relative topics (default /<robot>)"
    )
    pe.add_argument(
        "--world-convention",
        choices=("enu", "flu"),
        default="enu",
        help="rosbag2: axes of the log's world (as the vehicle's setting; enu passes through)",
    )
    pe.add_argument(
        "--ros-world", choices=("enu", "ned"), default="enu", help="rosbag2: axes of the bag's map"
    )
    pe.add_argument("-o", "--out", type=Path, default=None, help="output (default stdout, csv)")
    a = p.parse_args(argv)
    try:
        if a.cmd == "info":
            print(info_json(a.file) if a.json else format_info(log_info(a.file)))
            return 0
        return _export(a)
    except (FileNotFoundError, KeyError) as e:
        print(f"tdacm log: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
