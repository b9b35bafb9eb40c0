"""The ``tdacm`` command: ``tdacm <command> [args]``. Each command lives in its own module."""

from __future__ import annotations

import importlib
import sys
from importlib import metadata

COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("services.cli.run:main", "run one service: tdacm run <service> [--config F] [--set k=v]"),
    "up": ("services.cli.up:main", "run a stack of services from a compose file"),
    "init": ("services.cli.init:main", "write the shipped stacks and configs (deploy/) into DIR"),
    "topics": ("services.cli.bustools:topics", "list live topics with their rates"),
    "echo": ("services.cli.bustools:echo", "print decoded messages of a topic"),
    "health": ("services.cli.bustools:health", "show liveliness and health of services"),
    "model": ("services.cli.model:main", "arm/UAV model: statics and dynamic scenarios"),
    "vision": ("services.cli.vision:main", "line detection on an image, matcher training"),
    "calibrate": ("services.cli.calibrate:main", "camera, hand-eye, F/T calibration files"),
    "experiment": ("services.cli.experiment:main", "the paper's experiments, in process"),
    "record": ("services.cli.record:main", "record the bus to MCAP"),
    "replay": ("services.cli.replay:main", "replay an MCAP file onto the bus"),
    "resim": ("services.cli.resim:main", "re-simulate a service's core against a log"),
    "view": ("services.cli.view:main", "open or convert a recorded run in Rerun"),
    "log": ("services.cli.log:main", "inspect and export MCAP logs"),
    "operator": ("services.cli.operator:main", "operator commands: reset, start, stop, arm, ..."),
    "estop": ("services.cli.operator:estop", "engage (or --release) the e-stop"),
    "certs": ("services.cli.certs:main", "generate TLS certificates for the secure deploy"),
    "mavlink-key": ("services.vehicle.signing:main", "make a MAVLink 2 signing key file (0600)"),
}


def version() -> str:
    """The installed distribution's version (``pyproject.toml``), or 'unknown' from a bare
    source tree."""
    try:
        return metadata.version("tdacm")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def usage() -> str:
    width = max(len(c) for c in COMMANDS)
    lines = ["usage: tdacm <command> [args]   |   tdacm --version", "", "commands:"]
    lines += [f"  {c:<{width}}  {h}" for c, (_, h) in COMMANDS.items()]
    lines += ["", "tdacm <command> --help shows a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0 if args else 2
    if args[0] in ("-V", "--version"):
        print(f"tdacm {version()}")
        return 0
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"tdacm: unknown command {command!r}\n\n{usage()}", file=sys.stderr)
        return 2
    target, _ = COMMANDS[command]
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            print(f"tdacm {command}: not available in this installation ({exc.name})",
                  file=sys.stderr)
            return 2
        raise
    result = getattr(module, func_name)(rest)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
