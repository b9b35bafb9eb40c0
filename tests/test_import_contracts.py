"""The house rules as import contracts: ``lint-imports`` (pyproject.toml, [tool.importlinter])
keeps them (tdacm/ is pure, no service imports another, production imports no experiment,
schemas/ is a leaf), and the contracts name every package, so a new one is checked too."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
NOT_SERVICES = {"runtime", "cli"}
"""Packages under services/ that are not services: what services share, and the launcher."""


def _contracts() -> dict[str, dict[str, Any]]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    return {c["id"]: c for c in cfg["contracts"]}


def _packages(root: str) -> set[str]:
    return {p.name for p in (ROOT / root).iterdir()
            if p.is_dir() and (p / "__init__.py").exists()}


def test_contracts_name_every_package() -> None:
    c = _contracts()
    services = {f"services.{n}" for n in _packages("services") - NOT_SERVICES}
    assert set(c["services-independent"]["modules"]) == services
    core = {f"tdacm.{p.stem}" for p in (ROOT / "tdacm").iterdir()
            if (p.suffix == ".py" and p.stem != "__init__")
            or (p.is_dir() and (p / "__init__.py").exists())} - {"tdacm.experiments"}
    production = (services - {"services.experiments"}) | {"services.runtime"} | core
    assert set(c["production-no-experiments"]["source_modules"]) == production


def _lint_imports() -> str:
    exe = Path(sys.executable).with_name("lint-imports")
    found = str(exe) if exe.exists() else shutil.which("lint-imports")
    assert found, "lint-imports is missing: pip install -e '.[dev]'"
    return found


def test_import_contracts_are_kept() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([_lint_imports(), "--no-cache"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert f"{len(_contracts())} kept, 0 broken" in r.stdout
