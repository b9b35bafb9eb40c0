"""`tdacm record [--topics T ...] [--out FILE] [--duration S] [--set key=value ...]`.

A front end to the recorder service (``tdacm run recorder``): the options become ``--set``
overrides; any other recorder setting can be given with ``--set`` (see
``tdacm record --print-settings``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from services.recorder.service import RecorderSettings, expand_out
from services.recorder.service import main as recorder_main
from services.runtime.settings import load_settings
from tdacm.errors import ConfigError

EXIT_NOTHING = 1
"""Exit status when the recording holds no message: the bus gave nothing on the topics."""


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


def build_argv_overrides(a: argparse.Namespace) -> list[str]:
    """The ``--set`` overrides of :func:`build_argv` alone."""
    argv = build_argv(argparse.Namespace(**{**vars(a), "config": None, "print_settings": None}))
    return [argv[i + 1] for i in range(0, len(argv), 2) if argv[i] == "--set"]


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
    a = p.parse_args(argv)
    if a.print_settings:
        return recorder_main(build_argv(a))
    # the file name is fixed here (the effective settings' template, expanded once), so that
    # the recording can be checked when the recorder is done
    try:
        eff = load_settings(RecorderSettings, Path(a.config) if a.config else None,
                            build_argv_overrides(a))
    except ConfigError as exc:
        print(f"tdacm record: {exc}", file=sys.stderr)
        return 2
    out = expand_out(eff.out, eff.robot)
    a.overrides = [*a.overrides, f"out={out}"]
    rc = recorder_main(build_argv(a))
    if rc != 0:
        return rc
    n = _messages(out)
    if n == 0:
        print(f"tdacm record: nothing was recorded in {out}: no sample came on the topics asked "
              f"for ({' '.join(a.topics or ['**'])})", file=sys.stderr)
        return EXIT_NOTHING
    print(json.dumps({"out": str(out), "messages": n}))
    return 0


def _messages(path: Path) -> int:
    """Messages in a finished MCAP (from its summary); 0 when there is no file."""
    from mcap.reader import make_reader

    if not path.exists():
        return 0
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return 0
    return int(summary.statistics.message_count)


if __name__ == "__main__":
    raise SystemExit(main())
