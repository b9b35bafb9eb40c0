"""``tdacm init [DIR] [--force]``: write the shipped stacks and their configs into ``DIR/deploy``.

The stacks (``deploy/*.yaml``) name their configs relative to where they are started
(``--config deploy/config/sim.yaml``), and a user edits those configs (calibration, gains). A
wheel install has no source tree, so the wheel carries ``deploy/`` as data
(``<prefix>/share/tdacm/deploy``, pyproject.toml ``[tool.setuptools.data-files]``), and this
command copies it out; then, from ``DIR``, ``tdacm up deploy/sim.yaml`` runs as the README says.
From a source checkout the checkout's own ``deploy/`` is the source (an editable install's data
copy would be stale). Existing files are left alone unless ``--force``: the exit status is 2,
naming them.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from importlib import metadata
from pathlib import Path

DATA_PREFIX = ("share", "tdacm", "deploy")
"""Where the wheel's data files put ``deploy/`` under the install prefix."""


def shipped_deploy() -> Path:
    """The directory of the shipped ``deploy/`` tree: the source checkout's, else the installed
    distribution's data; LookupError when this installation has neither."""
    checkout = Path(__file__).resolve().parents[2] / "deploy"
    if (checkout / "sim.yaml").is_file() and (checkout.parent / "pyproject.toml").is_file():
        return checkout
    try:
        files = metadata.distribution("tdacm").files or []
    except metadata.PackageNotFoundError:
        files = []
    for f in files:  # RECORD names data files relative to site-packages (../../../share/...)
        if f.parts[-len(DATA_PREFIX) - 1:] == (*DATA_PREFIX, "sim.yaml"):
            return Path(str(f.locate())).resolve().parent
    raise LookupError("this installation carries no deploy/ tree (neither a source checkout "
                      "nor the tdacm wheel's share/tdacm/deploy data)")


def copy_tree(src: Path, dest: Path, force: bool) -> tuple[list[Path], list[Path]]:
    """Copy every file of ``src`` into ``dest`` (``__pycache__`` aside); returns (written,
    kept): the files written, and the existing ones left as they were (``force`` False)."""
    written: list[Path] = []
    kept: list[Path] = []
    for f in sorted(p for p in src.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        target = dest / f.relative_to(src)
        if target.exists() and not force:
            kept.append(target)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, target)
        written.append(target)
    return written, kept


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm init", description=__doc__.split("\n\n")[0])
    p.add_argument("dir", nargs="?", type=Path, default=Path("."),
                   help="where deploy/ goes (default: here)")
    p.add_argument("--force", action="store_true", help="overwrite files that exist")
    a = p.parse_args(argv)
    try:
        src = shipped_deploy()
    except LookupError as exc:
        print(f"tdacm init: {exc}", file=sys.stderr)
        return 2
    dest = a.dir / "deploy"
    if dest.resolve() == src.resolve():
        print(f"tdacm init: {dest} is the shipped tree itself", file=sys.stderr)
        return 2
    written, kept = copy_tree(src, dest, a.force)
    print(f"wrote {len(written)} files from {src} into {dest}")
    if kept:
        print(f"tdacm init: {len(kept)} files exist and were kept (--force overwrites): "
              + ", ".join(str(k) for k in kept), file=sys.stderr)
        return 2
    print(f"next: cd {a.dir} && tdacm up deploy/sim.yaml --for 60")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
