"""A compose stack under ``tdacm up`` for a benchmark, and its services' OS processes
(benchmarks/sim_rtf.py ``--stack``, benchmarks/stack_cpu.py).

``tdacm up`` starts each service as its own child (its own session) and logs
``started NAME (pid N)``; the pid of each compose service is read from that line, so a service
is named by its compose name whatever its instance name. A service's CPU and memory are those
of its process and every process below it."""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import psutil

from tests.support.procs import REPO, Proc, free_port, tdacm_argv

_STARTED = re.compile(r"\| started (\S+) \(pid (\d+)\)")
_PORT_VARS = re.compile(r"\$\{(TDACM_\w*PORT)\b")


def port_env(compose: Path, given: Mapping[str, str] | None = None) -> dict[str, str]:
    """A distinct free loopback port for every ``${TDACM_..._PORT}`` the compose file uses and
    ``given`` does not set, so that a benchmark's stack never meets another one on this host
    (deploy/hil.yaml's device protocols have fixed defaults)."""
    given = given or {}
    names = sorted(set(_PORT_VARS.findall(compose.read_text())) - set(given))
    taken = {int(v) for k, v in given.items() if k in names and v.isdigit()}
    ports: list[int] = []
    while len(ports) < len(names):
        p = free_port()
        if p not in taken and p not in ports:
            ports.append(p)
    return dict(zip(names, (str(p) for p in ports), strict=True))


@dataclass
class StackRun:
    """``tdacm up COMPOSE --for FOR_S`` with ``env``; its combined output in a temp file."""

    compose: Path
    env: dict[str, str]
    up: Proc

    @classmethod
    def start(cls, compose: Path, env: Mapping[str, str], for_s: float) -> StackRun:
        env = dict(env)
        up = Proc(tdacm_argv("up", str(compose), "--for", f"{for_s:g}"), env=env, cwd=REPO)
        return cls(compose, env, up)

    def output(self) -> str:
        return self.up.output()

    def wait_for_line(self, text: str, timeout_s: float) -> None:
        """Block until ``text`` appears in the output; RuntimeError if the launcher exits or
        ``timeout_s`` passes first."""
        deadline = time.monotonic() + timeout_s
        while text not in self.output():
            if time.monotonic() > deadline or not self.up.alive():
                raise RuntimeError(f"{self.compose.name}: no {text!r} in the launcher's output "
                                   f"within {timeout_s:g} s:\n{self.output()[-3000:]}")
            time.sleep(0.5)

    def pids(self) -> dict[str, int]:
        """Compose service name -> pid of its newest start (a restart replaces it)."""
        return {m[1]: int(m[2]) for m in _STARTED.finditer(self.output())}

    def stop(self, timeout_s: float = 120.0) -> int:
        """SIGTERM to the launcher (it stops every service in waves); its exit status."""
        self.up.signal(signal.SIGTERM)
        try:
            return self.up.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.up.kill()
            return -9


def tree(pid: int) -> list[psutil.Process]:
    """The process ``pid`` and every live process below it (empty if it is gone)."""
    try:
        p = psutil.Process(pid)
        return [p, *p.children(recursive=True)]
    except psutil.Error:
        return []


def cpu_s(procs: list[psutil.Process]) -> dict[int, float]:
    """s of CPU (user + system) each process has used so far, by pid."""
    out = {}
    for p in procs:
        with contextlib.suppress(psutil.Error):
            c = p.cpu_times()
            out[p.pid] = c.user + c.system
    return out


def rss_bytes(procs: list[psutil.Process]) -> int:
    """Resident set size of the processes together, bytes."""
    total = 0
    for p in procs:
        with contextlib.suppress(psutil.Error):
            total += p.memory_info().rss
    return total


def cpu_delta_s(before: dict[int, float], after: dict[int, float]) -> float:
    """CPU s used between two :func:`cpu_s` readings of one process tree (a process that
    appeared in between counts from its start; one that exited is not counted)."""
    return sum(c - before.get(pid, 0.0) for pid, c in after.items())
