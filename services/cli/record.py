"""`tdacm record [--topics T ...] [--out FILE] [--duration S] [--set key=value ...]`.

A front end to the recorder service (``tdacm run recorder``): the options become ``--set``
overrides; any other recorder setting can be given with ``--set`` (see
``tdacm record --print-settings``).
"""

from __future__ import annotations

import argparse
import json

from services.recorder.service import main as recorder_main


def build_argv(a: argparse.Namespace) -> list[str]:
    argv: list[str] = []
    if a.config:
        argv += ["--config", a.config]
    if a.topics:
        argv += ["--set", f"topics={json.dumps(a.topics)}"]
    if a.exclude:
        argv += ["--set", f"exclude={json.dumps(a.exclude)}"]
    if a.out:
        argv += ["--set", f"out={a.out}"]
    if a.duration is not None:
        argv += ["--set", f"duration_s={a.duration}"]
    if a.robot:
        argv += ["--set", f"robot={a.robot}"]
    if a.connect:
        argv += ["--set", f"zenoh.connect={json.dumps(a.connect)}"]
    for s in a.overrides:
        argv += ["--set", s]
    if a.print_settings:
        argv += ["--print-settings", a.print_settings]
    return argv


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm record", description="Record the bus to MCAP.")
    p.add_argument("--topics", nargs="+", help="relative topics (Zenoh wildcards), default **")
    p.add_argument("--exclude", nargs="+", help="relative topic globs not to record")
    p.add_argument("--out", help="output .mcap ({robot}, {utc} expand)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--robot", help="robot name (key prefix tdacm/<robot>)")
    p.add_argument("--connect", nargs="+", help="Zenoh endpoints, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--config", help="recorder settings YAML")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--print-settings", nargs="?", const="table", default=None,
                   choices=("table", "json"), help="every setting with its value, default and "
                   "description; 'json': the effective settings")
    return recorder_main(build_argv(p.parse_args(argv)))


if __name__ == "__main__":
    raise SystemExit(main())
