"""``tdacm topics``, ``echo`` and ``health`` against a live ticker on a real router."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from tests.support.bus import Bus
from tests.support.procs import REPO, Proc, tdacm_argv

TICKER = str(REPO / "tests" / "runtime" / "ticker.py")
NOMINAL_HZ = 50.0


def cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run(tdacm_argv(*args), capture_output=True, text=True, timeout=timeout,
                          cwd=REPO)


def test_topics_echo_health(zenoh_router: str, bus: Bus) -> None:
    ticker = Proc([sys.executable, TICKER, "--set", f"zenoh.connect=['{zenoh_router}']",
                   "--set", "health_period_s=0.3"])
    try:
        deadline = time.monotonic() + 10
        while "ticker" not in bus.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        res = cli("topics", "--connect", zenoh_router, "--json", "--duration", "1.5")
        assert res.returncode == 0, res.stderr
        rows = {r["topic"]: r for r in json.loads(res.stdout)}
        assert rows["test/in"]["type"] == "tdacm.v1.WrenchStamped"
        assert rows["test/in"]["rate_hz"] > 0.4 * NOMINAL_HZ  # loose: the box is shared
        assert "health/ticker" in rows

        res = cli("echo", "test/in", "--connect", zenoh_router, "--json", "--count", "3",
                  "--timeout", "10")
        assert res.returncode == 0, res.stderr
        msgs = [json.loads(line) for line in res.stdout.splitlines()]
        assert len(msgs) == 3
        assert all(m["message"]["wrench"]["linear"]["z"] == 1.0 for m in msgs)
        seqs = [int(m["message"]["header"]["seq"]) for m in msgs]
        assert seqs == sorted(seqs)

        res = cli("health", "--connect", zenoh_router, "--json", "--duration", "1.0")
        assert res.returncode == 0, res.stderr
        report = {e["service"]: e for e in json.loads(res.stdout)}
        assert report["ticker"]["alive"] and report["ticker"]["state"] == "running"
    finally:
        assert ticker.stop() == 0

    res = cli("echo", "test/in", "--connect", zenoh_router, "--count", "1", "--timeout", "0.5")
    assert res.returncode == 1 and "got 0 of 1" in res.stderr
    # a tool that saw nothing says so in its exit status, with or without --json
    res = cli("echo", "test/in", "--connect", zenoh_router, "--timeout", "0.5")
    assert res.returncode == 1 and "got 0 of any" in res.stderr
    for tool in ("topics", "health"):
        for fmt in ((), ("--json",)):
            res = cli(tool, "--connect", zenoh_router, "--robot", "nobody", "--duration", "0.5",
                      *fmt)
            assert res.returncode == 1, (tool, fmt, res.stdout, res.stderr)
