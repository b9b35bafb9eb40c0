"""``tdacm init``: the shipped deploy/ tree into a directory, existing files kept unless
``--force`` (the wheel's data-files copy: tests/test_wheel.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.cli import init
from tests.support.procs import REPO


def _files(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*"))
            if f.is_file() and "__pycache__" not in f.parts}


def test_init_writes_the_shipped_tree_and_keeps_edits(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert init.shipped_deploy() == REPO / "deploy"  # a source checkout uses its own tree
    assert init.main([str(tmp_path)]) == 0
    assert _files(tmp_path / "deploy") == _files(REPO / "deploy")
    assert "tdacm up deploy/sim.yaml" in capsys.readouterr().out
    edited = tmp_path / "deploy" / "config" / "sim.yaml"
    edited.write_text("# my calibration\n")
    assert init.main([str(tmp_path)]) == 2  # kept, and the exit status says so
    err = capsys.readouterr().err
    assert "were kept" in err and str(edited) in err
    assert edited.read_text() == "# my calibration\n"
    assert init.main([str(tmp_path), "--force"]) == 0
    assert _files(tmp_path / "deploy") == _files(REPO / "deploy")
    assert init.main([str(REPO)]) == 2  # never onto the shipped tree itself
