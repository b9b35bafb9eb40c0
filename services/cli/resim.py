"""`tdacm resim FILE [--service controller | --target module:factory] [--set k=v]
[--tolerance P=ABS[:REL]] [--order auto|service|log|stamp] [--json]`: re-simulate a service's
core against a log and print the diff.
The service's settings are those the log recorded (its ``tdacm.settings.<instance>`` record),
with ``--config`` and ``--set`` on top; a log without that record (recorded before 2026-12-22)
falls back to the defaults, with a note on stderr: pass the run's ``--config``/``--set`` then.
Exit status 0 when every output is within tolerance, 1 when not, 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import sys

from services.recorder.resim import (
    DEFAULT_IGNORE,
    TARGETS,
    load_target,
    parse_tolerance,
    resim,
)
from tdacm.errors import TdacmError


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm resim", description=__doc__.splitlines()[0])
    p.add_argument("file")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--service", choices=sorted(TARGETS),
                   help="a project service (default: controller)")
    g.add_argument("--target", help="module:factory of any resim target (A/B a changed core)")
    p.add_argument("--tolerance", action="append", default=[], metavar="PATTERN=ABS[:REL]",
                   help="per-field tolerance, fnmatch on topic.field (default abs 1e-9)")
    p.add_argument("--ignore", action="append", default=[], metavar="PATTERN",
                   help="topic.field patterns not compared (added to the defaults)")
    p.add_argument("--order", choices=("auto", "service", "log", "stamp"), default="auto",
                   help="input order: as the service ran (auto, when the target knows), "
                        "as received, or by header stamp")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="settings of the service (as tdacm run)")
    p.add_argument("--config", help="settings YAML of the service (over the recorded ones)")
    p.add_argument("--ignore-recorded-settings", action="store_true",
                   help="start from the defaults, not from the log's settings record")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    a = p.parse_args(argv)
    try:
        target = load_target(a.service or a.target or "controller", a.overrides, a.config,
                             recorded=not a.ignore_recorded_settings)
        rep = resim(a.file, target, parse_tolerance(a.tolerance),
                    ignore=DEFAULT_IGNORE + tuple(a.ignore), order=a.order)
    except (TdacmError, FileNotFoundError) as e:
        print(f"tdacm resim: {e}", file=sys.stderr)
        return 2
    if "no settings record" in rep.settings:
        print(f"tdacm resim: note: {rep.settings}; pass the run's --config/--set",
              file=sys.stderr)
    print(json.dumps(rep.as_dict(), indent=2) if a.json else rep.format())
    return 0 if rep.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
