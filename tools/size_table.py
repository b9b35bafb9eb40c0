"""The size rule's table: every hand-written Python file's length and every function over the
limit (issue 19, item 6).

The rule (CONTRIBUTING.md): no hand-written file over ``MAX_FILE_LINES`` lines and no function
over ``MAX_FUNCTION_LINES``, unless its docstring (the module's, for a file) holds a paragraph
that starts with ``Size rule:`` and says why, e.g. a numba kernel that must stay one function.
Generated files (``schemas/*_pb2.py``, ``*_pb2.pyi``) are not hand-written and not counted.

    python tools/size_table.py            # the table of what is over the limits, then a summary
    python tools/size_table.py --all      # every file, longest first
    python tools/size_table.py --json     # one JSON object

Exits 1 when something breaks the rule without saying why (tests/test_size_rule.py runs it).
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80
ROOTS = ("tdacm", "services", "schemas", "benchmarks", "tools", "docs", "tests")
EXCUSE = "Size rule:"


@dataclass(frozen=True)
class Item:
    """One file or function: where, how many lines, and whether its docstring excuses it."""

    path: str
    name: str  # "" for a whole file, else the function's qualified name
    lines: int
    excused: bool


def _excused(node: ast.AST) -> bool:
    doc = ast.get_docstring(node, clean=True) if isinstance(
        node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) else None
    return doc is not None and any(p.strip().startswith(EXCUSE) for p in doc.split("\n\n"))


def _functions(tree: ast.Module) -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """Every function and method with its dotted name (``Class.method``, ``outer.inner``)."""
    out: list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                out.append((prefix + child.name, child))
                walk(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(tree, "")
    return out


def hand_written(root: Path) -> list[Path]:
    """The checked files under ``root``'s ``ROOTS``, generated protobuf code left out."""
    files: list[Path] = []
    for top in ROOTS:
        files += [p for p in (root / top).rglob("*.py") if "_pb2" not in p.name]
    return sorted(f for f in files if ".venv" not in f.parts)


def measure(root: Path) -> tuple[list[Item], list[Item]]:
    """``(files, long_functions)``: every file's length, and each function over the limit."""
    files: list[Item] = []
    funcs: list[Item] = []
    for path in hand_written(root):
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text, filename=str(path))
        rel = str(path.relative_to(root))
        files.append(Item(rel, "", len(text.splitlines()), _excused(tree)))
        for name, fn in _functions(tree):
            n = (fn.end_lineno or fn.lineno) - fn.lineno + 1
            if n > MAX_FUNCTION_LINES:
                funcs.append(Item(rel, name, n, _excused(fn)))
    return files, funcs


def violations(root: Path) -> list[Item]:
    """What breaks the rule without a ``Size rule:`` paragraph, longest first."""
    files, funcs = measure(root)
    bad = [f for f in files if f.lines > MAX_FILE_LINES and not f.excused]
    bad += [f for f in funcs if not f.excused]
    return sorted(bad, key=lambda i: -i.lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--all", action="store_true", help="list every file, longest first")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    files, funcs = measure(a.root)
    bad = violations(a.root)
    over = [f for f in files if a.all or f.lines > MAX_FILE_LINES]
    if a.json:
        print(json.dumps({"max_file_lines": MAX_FILE_LINES,
                          "max_function_lines": MAX_FUNCTION_LINES,
                          "files": [asdict(f) for f in sorted(over, key=lambda i: -i.lines)],
                          "long_functions": [asdict(f) for f in funcs],
                          "violations": [asdict(f) for f in bad]}, indent=1))
    else:
        print("| file | function | lines | excused |\n|---|---|---|---|")
        for it in sorted(over + funcs, key=lambda i: -i.lines):
            print(f"| {it.path} | {it.name or '(file)'} | {it.lines} | "
                  f"{'yes' if it.excused else 'no'} |")
        print(f"\n{len(files)} files, longest {max(f.lines for f in files)} lines; "
              f"{len(funcs)} functions over {MAX_FUNCTION_LINES} lines; "
              f"{len(bad)} break the rule")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
