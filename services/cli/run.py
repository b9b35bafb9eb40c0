"""``tdacm run <service>``: run one service in this process.

``<name>`` runs ``services.<name>.service:main``; ``<pkg>.<module>`` runs
``services.<pkg>.<module>:main`` (emulators, e.g. ``force.emulator``); ``router`` runs the Zenoh
router of a stack.
"""

from __future__ import annotations

import importlib
import re
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

ALIASES = {"router": "services.runtime.router"}
NAME = re.compile(r"^[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)?$")


def resolve(name: str) -> Callable[[list[str] | None], int]:
    """The ``main`` of a service by name, or raise LookupError saying what is available."""
    if not NAME.match(name):
        raise LookupError(f"service names look like 'sim' or 'force.emulator', got {name!r}")
    module_name = ALIASES.get(name) or (
        f"services.{name}" if "." in name else f"services.{name}.service")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            raise LookupError(f"no service {name!r} (no module {module_name})") from None
        raise
    main = getattr(module, "main", None)
    if main is None:
        raise LookupError(f"{module_name} has no main(argv)")
    return main  # type: ignore[no-any-return]


def available() -> list[str]:
    """The names ``tdacm run`` takes: every ``services/<name>/service.py``, every emulator
    module ``services/<name>/emulator.py`` as ``<name>.emulator``, and the router."""
    root = Path(importlib.import_module("services").__file__ or "").parent
    names = ["router"]
    for pkg in sorted(p for p in root.iterdir() if (p / "__init__.py").is_file()):
        if pkg.name == "runtime":
            continue
        if (pkg / "service.py").is_file():
            names.append(pkg.name)
        names += [f"{pkg.name}.{m.stem}" for m in sorted(pkg.glob("emulator*.py"))]
    return names


def _usage() -> str:
    names = available()
    lines = [__doc__.strip(), "", "usage: tdacm run <service> [--config FILE] [--set KEY=VALUE ...]"
             " [--print-settings [json]]", "", "services:"]
    lines += textwrap.wrap(", ".join(names), 96, initial_indent="  ", subsequent_indent="  ")
    lines += ["", "tdacm run <service> --help shows its options, --print-settings every",
              "setting with its value, default and description."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0 if args else 2
    try:
        service_main = resolve(args[0])
    except LookupError as exc:
        print(f"tdacm run: {exc}\navailable: {', '.join(available())}", file=sys.stderr)
        return 2
    return int(service_main(args[1:]) or 0)
