"""Packaging that installs what it imports (issue 20 item 1): every third-party module that the
shipped code (tdacm/, services/, schemas/) imports belongs to a distribution that
pyproject.toml declares, among the dependencies or, for an import that is optional at run time,
in an extra; and the lower bounds the code is known to need are the declared ones."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib import metadata

from tests.support.procs import REPO

SHIPPED = ("tdacm", "services", "schemas")
OWN = {"tdacm", "services", "schemas", "tests", "benchmarks", "tools", "__future__"}


def _name(req: str) -> set[str]:
    """A requirement's distribution, and the distributions its extras name where they are
    packages of their own (``dask[distributed]`` brings ``distributed``)."""
    m = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*(?:\[([^\]]*)\])?", req)
    assert m, req
    out = {m.group(1)}
    out |= {e.strip() for e in (m.group(2) or "").split(",") if e.strip()}
    return {n.lower().replace("_", "-") for n in out}


def _imports() -> dict[str, set[str]]:
    """Top-level third-party module -> the shipped files that import it."""
    found: dict[str, set[str]] = {}
    for root in SHIPPED:
        for f in sorted((REPO / root).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    top = n.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in OWN:
                        found.setdefault(top, set()).add(str(f.relative_to(REPO)))
    return found


def _project() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


def test_every_imported_package_is_declared() -> None:
    proj = _project()
    declared = set().union(*(_name(r) for r in proj["dependencies"]))
    extras = set().union(*(_name(r) for v in proj["optional-dependencies"].values() for r in v))
    dists = metadata.packages_distributions()
    missing = {}
    for module, files in _imports().items():
        names = {d.lower().replace("_", "-") for d in dists.get(module, [])}
        assert names, f"{module} (imported by {sorted(files)}) is not installed here"
        if not names & (declared | extras):
            missing[module] = sorted(files)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_declared_lower_bounds_meet_what_the_code_needs() -> None:
    """The generated schemas/*_pb2.py check the protobuf runtime's version at import; the
    viewer logs rr.Scalars / rr.SeriesLines, which rerun-sdk has from 0.23."""
    reqs = {next(iter(_name(r))): r for r in _project()["dependencies"]}
    gen = (REPO / "schemas" / "arm_pb2.py").read_text()
    m = re.search(r"ValidateProtobufRuntimeVersion\(\s*_runtime_version\.Domain\.PUBLIC,\s*"
                  r"(\d+),\s*(\d+),\s*(\d+),", gen)
    assert m, "schemas/arm_pb2.py: no runtime version check found"
    need = ".".join(m.groups())
    assert f">={need}" in reqs["protobuf"], (reqs["protobuf"], need)
    lo = re.search(r">=\s*0\.(\d+)", reqs["rerun-sdk"])
    assert lo and int(lo.group(1)) >= 23, reqs["rerun-sdk"]
