"""Real OS processes for tests: a Zenoh router and services started through the CLI."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    """A TCP port on loopback that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(port: int, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.02)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout_s} s")


class Proc:
    """A child process whose combined output goes to a temp file (no pipe can fill up)."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None,
                 cwd: Path | None = None) -> None:
        self.argv = argv
        self._log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - lives as long as the process
            prefix="tdacm-test-", suffix=".log", delete=False)
        full_env = dict(os.environ)
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env.update(env or {})
        self.popen = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=full_env, cwd=cwd or REPO)
        self.pid = self.popen.pid

    def output(self) -> str:
        return Path(self._log.name).read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.popen.send_signal(sig)

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; returns the exit status."""
        if self.alive():
            self.popen.send_signal(signal.SIGTERM)
            try:
                return self.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
        return self.popen.wait()

    def wait(self, timeout_s: float) -> int:
        return self.popen.wait(timeout_s)

    def kill(self) -> None:
        if self.alive():
            self.popen.kill()
            self.popen.wait()


def tdacm_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "services.cli.main", *args]


def start_router(port: int | None = None, *sets: str) -> tuple[Proc, str]:
    """``tdacm run router`` on loopback (``sets``: extra ``--set`` overrides)."""
    port = port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    extra = [a for s in sets for a in ("--set", s)]
    proc = Proc(tdacm_argv("run", "router", "--set", f"zenoh.listen=['{endpoint}']",
                           "--set", "health_period_s=0.5", *extra))
    try:
        wait_port(port)
    except TimeoutError:
        proc.kill()
        raise RuntimeError(f"router did not start:\n{proc.output()}") from None
    return proc, endpoint


def start_service(name: str, endpoint: str, *sets: str, env: dict[str, str] | None = None,
                  config: str | None = None) -> Proc:
    """``tdacm run <name>`` connected to ``endpoint``, with extra ``--set`` overrides."""
    args = ["run", name, "--set", f"zenoh.connect=['{endpoint}']", "--set", "health_period_s=0.5"]
    if config:
        args += ["--config", config]
    for s in sets:
        args += ["--set", s]
    return Proc(tdacm_argv(*args), env=env)
