"""The size rule (issue 19, item 6; CONTRIBUTING.md): no hand-written file over 500 lines and no
function over 80, unless its docstring says why in a ``Size rule:`` paragraph.

``tools/size_table.py`` prints the table. What still breaks the rule is listed in ``UNPAID``, a
ratchet: a new violation fails here, and so does an entry that has been fixed but not struck
from the list, so the list only shrinks. The rule is met when ``UNPAID`` is empty.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "size_table.py"

# (path, function) still over the limit; "" is the whole file. Strike an entry when it is split.
UNPAID: set[tuple[str, str]] = set()


def _tool():  # tools/ is not a package: load the script as a module
    spec = importlib.util.spec_from_file_location("size_table", TOOL)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_no_new_violation_and_the_list_only_shrinks() -> None:
    found = {(v.path, v.name) for v in _tool().violations(ROOT)}
    new = sorted(found - UNPAID)
    paid = sorted(UNPAID - found)
    assert not new, f"over the size rule (split it, or say why in a 'Size rule:' paragraph): {new}"
    assert not paid, f"now within the size rule: strike these from UNPAID: {paid}"


def test_an_excuse_must_be_written_in_the_docstring(tmp_path: Path) -> None:
    tool = _tool()
    body = "\n".join(f"    x{i} = {i}" for i in range(tool.MAX_FUNCTION_LINES))
    (tmp_path / "tdacm").mkdir()
    (tmp_path / "tdacm" / "long.py").write_text(f"def f():\n{body}\n")
    (tmp_path / "tdacm" / "ok.py").write_text(
        f'def g():\n    """A kernel.\n\n    Size rule: numba inlines one function only.\n    """\n'
        f"{body}\n")
    bad = tool.violations(tmp_path)
    assert [(v.path, v.name) for v in bad] == [("tdacm/long.py", "f")]
    assert bad[0].lines == tool.MAX_FUNCTION_LINES + 1


def test_the_table_prints_and_exits_nonzero_while_the_rule_is_broken() -> None:
    r = subprocess.run([sys.executable, str(TOOL)], capture_output=True, text=True, timeout=120)
    assert "| file | function | lines | excused |" in r.stdout
    assert r.returncode == (1 if UNPAID else 0), r.stderr
