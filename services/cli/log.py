"""`tdacm log info FILE [--json]` and `tdacm log export FILE --topic T --csv [-o OUT]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.recorder.logtools import export_csv, format_info, info_json, log_info


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm log", description="Inspect and export MCAP logs.")
    sub = p.add_subparsers(dest="cmd", required=True)
    pi = sub.add_parser("info", help="topics, counts, rates, gaps and metadata of a log")
    pi.add_argument("file", type=Path)
    pi.add_argument("--json", action="store_true", help="print one JSON object")
    pe = sub.add_parser("export", help="one topic as CSV (flattened fields)")
    pe.add_argument("file", type=Path)
    pe.add_argument("--topic", required=True, help="topic, e.g. force/wrench")
    pe.add_argument("--csv", action="store_true", required=True, help="CSV output (the format)")
    pe.add_argument("-o", "--out", type=Path, default=None, help="output file (default stdout)")
    a = p.parse_args(argv)
    try:
        if a.cmd == "info":
            print(info_json(a.file) if a.json else format_info(log_info(a.file)))
            return 0
        if a.out is None:
            n = export_csv(a.file, a.topic, sys.stdout)
        else:
            with open(a.out, "w", newline="") as f:
                n = export_csv(a.file, a.topic, f)
        print(f"exported {n} rows of {a.topic}", file=sys.stderr)
        return 0
    except (FileNotFoundError, KeyError) as e:
        print(f"tdacm log: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
