"""``tdacm up --check FILE``: validate a stack without starting it.

The compose file is parsed as ``tdacm up`` parses it (unknown keys, dependency cycles, restart
policies; :mod:`services.cli.compose`), with every profile's services in. Then each ``tdacm run
<service>`` command's settings are built exactly as the service would build them at start-up:
its settings model, its ``--config`` file and ``--set`` overrides, and the ``TDACM_SET`` of the
environment the launcher gives it (the file's ``environment`` after ``${VAR}`` expansion, over
this shell's). Nothing is started and nothing joins the bus. Other commands are checked for an
executable on PATH.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import io
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from services.cli.compose import ServiceSpec, load_stack
from services.cli.run import resolve
from services.runtime.service import Service, settings_from_cli
from tdacm.errors import ConfigError


@dataclass(frozen=True)
class CheckResult:
    """One service of the stack: ``ok`` False with the reason in ``detail``; ``checked`` False
    where there was nothing to validate beyond the command (a program without a settings
    model)."""

    name: str
    ok: bool
    checked: bool
    detail: str


def _all_profiles(path: Path) -> list[str]:
    import yaml

    doc = yaml.safe_load(path.read_text()) or {}
    names: set[str] = set()
    for raw in (doc.get("services") or {}).values():
        if isinstance(raw, dict) and isinstance(raw.get("profiles"), list):
            names.update(map(str, raw["profiles"]))
    return sorted(names)


def _service_class(module_main: object) -> type[Service] | None:
    """The Service subclass defined in the module of a ``tdacm run`` target, if exactly one."""
    module = importlib.import_module(getattr(module_main, "__module__", ""))
    found = [c for _, c in inspect.getmembers(module, inspect.isclass)
             if issubclass(c, Service) and c is not Service and c.__module__ == module.__name__
             and getattr(c, "settings_type", None) is not None]
    return found[0] if len(found) == 1 else None


def check_service(spec: ServiceSpec) -> CheckResult:
    """Validate one service's command and settings (module doc)."""
    argv = spec.argv
    if argv[0] != "tdacm":
        exe = argv[0] if argv[0] not in ("python", "python3") else "python3"
        ok = shutil.which(exe) is not None
        return CheckResult(spec.name, ok, False, "" if ok else f"{exe!r} is not on PATH")
    if argv[1:2] != ["run"] or len(argv) < 3:
        return CheckResult(spec.name, True, False, f"tdacm {' '.join(argv[1:2])}: not a service")
    try:
        cls = _service_class(resolve(argv[2]))
    except LookupError as exc:
        return CheckResult(spec.name, False, True, str(exc))
    if cls is None:
        return CheckResult(spec.name, True, False, f"{argv[2]}: no settings model to check")
    out, err = io.StringIO(), io.StringIO()
    saved = os.environ.get("TDACM_SET")
    os.environ["TDACM_SET"] = spec.environment.get("TDACM_SET", saved or "")
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            res = settings_from_cli(cls.name, cls.settings_type, [*argv[3:],
                                                                  "--print-settings", "json"])
    except SystemExit as exc:  # argparse: an unknown option
        res = int(exc.code or 2)
    finally:
        if saved is None:
            os.environ.pop("TDACM_SET", None)
        else:
            os.environ["TDACM_SET"] = saved
    if res != 0:
        return CheckResult(spec.name, False, True, err.getvalue().strip() or f"exit {res}")
    return CheckResult(spec.name, True, True, "")


def check_stack(path: Path, env: dict[str, str] | None = None) -> list[CheckResult]:
    """Every service of the compose file at ``path``, every profile included; raises
    ConfigError for a file that ``tdacm up`` would refuse."""
    try:
        profiles = _all_profiles(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc
    stack = load_stack(path, env=env, profiles=profiles)
    return [check_service(stack.services[n]) for n in stack.order]


def main(path: Path, env: dict[str, str] | None = None) -> int:
    """Print one line per service and the verdict; 0 when every service passes, else 2.
    ``env``: the compose file's expansion variables (None: this process's environment)."""
    try:
        results = check_stack(path, env)
    except ConfigError as exc:
        print(f"tdacm up --check: {exc}")
        return 2
    for r in results:
        mark = "ok " if r.ok else "BAD"
        note = "" if r.checked else " (command only)"
        print(f"  {mark} {r.name}{note}{': ' + r.detail if r.detail else ''}")
    bad = [r.name for r in results if not r.ok]
    print(f"{path}: {len(results)} services, " + (f"{len(bad)} with problems: "
                                                   f"{', '.join(bad)}" if bad else "all valid"))
    return 2 if bad else 0
