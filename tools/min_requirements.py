"""Print pyproject.toml's requirements at their declared lower bounds, one pip requirement a
line: every ``>=X`` becomes ``==X``; an exact pin (``==X``) stays; a requirement with no lower
bound is an error (issue 20: the lower bounds are the versions the code needs, and CI installs
them). Environment markers and extras are kept.

    python tools/min_requirements.py            # the run-time dependencies
    python tools/min_requirements.py dev        # and the ``dev`` extra's
    python tools/min_requirements.py --constraints dev > min.txt
    pip install -c min.txt -e '.[dev]'          # what .ci/run does: the suite at the minimums

``--constraints`` drops the extras (``dask[distributed]`` -> ``dask``): pip refuses extras in a
constraints file; the requirement itself still brings them.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def lower_bound(req: Requirement) -> str:
    """The version ``req`` must be installed at: its ``==`` pin or its ``>=`` bound."""
    pins = [s.version for s in req.specifier if s.operator in ("==", "===")]
    lows = [s.version for s in req.specifier if s.operator == ">="]
    if pins:
        return pins[0]
    if len(lows) != 1:
        raise ValueError(f"{req}: needs exactly one '>=' lower bound (or an '==' pin)")
    return lows[0]


def pinned(text: str, constraint: bool = False) -> str:
    """One requirement string at its lower bound (``numpy>=1.26,<3`` -> ``numpy==1.26``);
    ``constraint``: without extras, as a pip constraints file needs."""
    req = Requirement(text)
    extras = f"[{','.join(sorted(req.extras))}]" if req.extras and not constraint else ""
    marker = f"; {req.marker}" if req.marker else ""
    return f"{req.name}{extras}=={lower_bound(req)}{marker}"


def requirements(project: dict, extras: list[str], constraint: bool = False) -> list[str]:
    """The project's dependencies, then each named extra's, at their lower bounds, without
    repeats (an extra may list a run-time dependency again)."""
    texts = list(project["dependencies"])
    optional = project.get("optional-dependencies", {})
    for extra in extras:
        if extra not in optional:
            raise ValueError(f"no extra {extra!r} in pyproject.toml (has {sorted(optional)})")
        texts += optional[extra]
    out: list[str] = []
    for t in texts:
        line = pinned(t, constraint)
        if line not in out:
            out.append(line)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("extras", nargs="*", help="extras whose requirements to add (e.g. dev)")
    parser.add_argument("--constraints", action="store_true",
                        help="a pip constraints file (no extras): pip install -c FILE ...")
    parser.add_argument("--pyproject", type=Path, default=PYPROJECT)
    args = parser.parse_args(argv)
    project = tomllib.loads(args.pyproject.read_text())["project"]
    try:
        lines = requirements(project, args.extras, args.constraints)
    except ValueError as exc:
        print(f"min_requirements: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
