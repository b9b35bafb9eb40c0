"""Regenerate the Python code of the wire contract: ``python -m schemas.generate [--check]``.

The ``.proto`` files are the source of truth. Generated modules are committed so that a plain
install needs no protoc; ``--check`` (and ``tests/runtime/test_schemas.py``) fails when they are stale.
"""

from __future__ import annotations

import argparse
import filecmp
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCHEMAS = ROOT / "schemas"


def protos() -> list[Path]:
    return sorted(SCHEMAS.glob("*.proto"))


def generate(out_dir: Path) -> list[Path]:
    """Run protoc (from grpcio-tools) on every schemas/*.proto into ``out_dir``/schemas."""
    from grpc_tools import protoc  # dev dependency: only needed to regenerate

    (out_dir / "schemas").mkdir(parents=True, exist_ok=True)
    args = ["protoc", f"-I{ROOT}", f"--python_out={out_dir}", f"--pyi_out={out_dir}"]
    args += [str(p.relative_to(ROOT)) for p in protos()]
    if protoc.main(args) != 0:
        raise RuntimeError(f"protoc failed on {args}")
    return sorted((out_dir / "schemas").glob("*_pb2.py*"))


def stale_files() -> list[str]:
    """Names of generated files that differ from a fresh generation."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh = generate(Path(tmp))
        stale = [f.name for f in fresh if not (SCHEMAS / f.name).exists()
                 or not filecmp.cmp(f, SCHEMAS / f.name, shallow=False)]
        names = {f.name for f in fresh}
        stale += [p.name for p in SCHEMAS.glob("*_pb2.py*") if p.name not in names]
        return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--check", action="store_true", help="fail if generated code is stale")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_files()
        if stale:
            print(f"stale generated code: {', '.join(stale)}; run python -m schemas.generate")
            return 1
        print("generated code is up to date")
        return 0
    generate(ROOT)
    print(f"generated {len(protos())} schemas")
    return 0


if __name__ == "__main__":
    sys.exit(main())
