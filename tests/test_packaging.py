"""Packaging that installs what it imports (issue 20 item 1): every third-party module that the
shipped code (tdacm/, services/, schemas/) imports belongs to a distribution that
pyproject.toml declares, among the dependencies or, for an import that is optional at run time,
in an extra; and the lower bounds the code is known to need are the declared ones."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path
from types import ModuleType

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

from tests.support.procs import REPO

SHIPPED = ("tdacm", "services", "schemas")
OWN = {"tdacm", "services", "schemas", "tests", "benchmarks", "tools", "__future__"}
LOWER_BOUNDS_ENV = "TDACM_CI_LOWER_BOUNDS"
"""Set by .ci/run, which installs every requirement at its lower bound: then the installed
versions must be exactly those (the suite is the lower-bounds run)."""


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


def _owner(module: str) -> list[str]:
    """The distribution whose files hold ``module``, for a package that a .pth file puts on the
    path (rerun-sdk 0.23: ``rerun_sdk/rerun``), which packages_distributions() misses."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin:
        return []
    origin = Path(spec.origin).resolve()
    return [d.metadata["Name"] for d in metadata.distributions()
            if any(f.name == origin.name and Path(str(f.locate())).resolve() == origin
                   for f in d.files or [])]


def _project() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


def test_every_imported_package_is_declared() -> None:
    proj = _project()
    declared = set().union(*(_name(r) for r in proj["dependencies"]))
    extras = set().union(*(_name(r) for v in proj["optional-dependencies"].values() for r in v))
    dists = metadata.packages_distributions()
    missing = {}
    for module, files in _imports().items():
        names = {d.lower().replace("_", "-") for d in dists.get(module, []) or _owner(module)}
        assert names, f"{module} (imported by {sorted(files)}) is not installed here"
        if not names & (declared | extras):
            missing[module] = sorted(files)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_declared_lower_bounds_meet_what_the_code_needs() -> None:
    """The generated schemas/*_pb2.py check the protobuf runtime's version at import; the
    viewer logs rr.Scalars / rr.SeriesLines, which rerun-sdk has from 0.23, and ``tdacm view
    --native`` runs ``rerun mcap convert``, which its CLI has from 0.25 (0.24's has no ``mcap``)."""
    reqs = {next(iter(_name(r))): r for r in _project()["dependencies"]}
    gen = (REPO / "schemas" / "arm_pb2.py").read_text()
    m = re.search(r"ValidateProtobufRuntimeVersion\(\s*_runtime_version\.Domain\.PUBLIC,\s*"
                  r"(\d+),\s*(\d+),\s*(\d+),", gen)
    assert m, "schemas/arm_pb2.py: no runtime version check found"
    need = ".".join(m.groups())
    assert f">={need}" in reqs["protobuf"], (reqs["protobuf"], need)
    lo = re.search(r">=\s*0\.(\d+)", reqs["rerun-sdk"])
    assert lo and int(lo.group(1)) >= 25, reqs["rerun-sdk"]


def _min_requirements() -> ModuleType:
    spec = importlib.util.spec_from_file_location("min_requirements",
                                                  REPO / "tools" / "min_requirements.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _declared(extras: tuple[str, ...] = ("dev",)) -> list[Requirement]:
    proj = _project()
    texts = list(proj["dependencies"]) + [r for e in extras for r in proj["optional-dependencies"][e]]
    return [Requirement(t) for t in texts]


def test_no_installed_distribution_shadows_our_top_level_names() -> None:
    """mcap 1.1.0 and mcap-protobuf-support 0.5.0 install a top-level ``tests`` package, which
    takes ``tests.support`` from this suite (pytest stops at conftest.py): hence mcap >= 1.2.1
    and mcap-protobuf-support >= 0.5.2."""
    dists = metadata.packages_distributions()
    foreign = {name: sorted(d for d in dists.get(name, []) if d.lower() != "tdacm")
               for name in OWN - {"__future__"}}
    assert not {k: v for k, v in foreign.items() if v}, foreign


def test_every_requirement_has_a_lower_bound() -> None:
    """tools/min_requirements.py turns each ``>=X`` into ``==X`` (an exact pin stays); a
    requirement without a lower bound is refused, and every extra is covered."""
    tool = _min_requirements()
    proj = _project()
    lines = tool.requirements(proj, sorted(proj["optional-dependencies"]))
    assert all("==" in line for line in lines), lines
    declared = {Requirement(t).name for v in [proj["dependencies"],
                                                *proj["optional-dependencies"].values()] for t in v}
    assert {Requirement(line).name for line in lines} == declared
    assert tool.pinned("numpy>=2.0,<3") == "numpy==2.0" and tool.pinned("a==5.0.0") == "a==5.0.0"
    assert tool.pinned("dask[distributed]>=2026.8,<2027", constraint=True) == "dask==2026.8"
    with pytest.raises(ValueError, match="lower bound"):
        tool.pinned("numpy<3")


def test_the_installed_versions_are_the_declared_ones() -> None:
    """Every run-time and dev requirement is installed inside its declared range; in the CI run
    (LOWER_BOUNDS_ENV set) at exactly its lower bound, so a bound that the code outgrew fails the
    suite there instead of at a user's ``import``."""
    tool = _min_requirements()
    at_minimum = os.environ.get(LOWER_BOUNDS_ENV) == "1"
    wrong = {}
    for req in _declared():
        have = Version(metadata.version(req.name))
        low = Version(tool.lower_bound(req))
        if not req.specifier.contains(have, prereleases=True):
            wrong[req.name] = f"{have} not in {req.specifier}"
        elif at_minimum and Version(have.public) != low:
            wrong[req.name] = f"{have}, but this run installs the lower bound {low}"
    assert not wrong, wrong
