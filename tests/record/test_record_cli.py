"""``tdacm record`` says whether it recorded anything: exit 1 with the reason for an empty
recording, 0 and the message count otherwise (issue 20, the bus tools' exit statuses)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from tests.support.bus import Bus
from tests.support.procs import REPO, Proc, tdacm_argv

TICKER = str(REPO / "tests" / "runtime" / "ticker.py")


def _record(router: str, out: Path, *topics: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(tdacm_argv("record", "--connect", router, "--duration", "2",
                                     "--out", str(out), "--topics", *topics),
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def test_an_empty_recording_exits_1_and_a_full_one_0(zenoh_router: str, bus: Bus,
                                                      tmp_path: Path) -> None:
    res = _record(zenoh_router, tmp_path / "empty.mcap", "nothing/here")
    assert res.returncode == 1, res.stdout + res.stderr
    assert "nothing was recorded" in res.stderr and "nothing/here" in res.stderr
    ticker = Proc([sys.executable, TICKER, "--set", f"zenoh.connect=['{zenoh_router}']"])
    try:
        deadline = time.monotonic() + 10
        while "ticker" not in bus.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        res = _record(zenoh_router, tmp_path / "full.mcap", "test/in")
    finally:
        ticker.stop()
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["out"] == str(tmp_path / "full.mcap") and summary["messages"] > 10
