"""services.runtime.signals: a stop signal is noted without a lock, so a storm of signals into a
loop that clears and waits on an Event (as the service loop does) never deadlocks it. The handler
the runtime had before, which set the Event itself, hung such a loop (1 run of 4 with ~770
signals) or died of a RecursionError (2 of 4)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from services.runtime.signals import StopSignal
from tests.support.procs import REPO

CHILD = r"""
import signal, sys, threading, time
from services.runtime.signals import StopSignal
sig = StopSignal((signal.SIGUSR1, signal.SIGTERM))
wake = threading.Event()
print("ready", flush=True)
n = 0
while sig.signum != signal.SIGTERM:  # the service loop's pattern: wait, clear, check
    wake.wait(0.0005)
    wake.clear()
    n += 1
print("stopped", n, flush=True)
"""


def test_a_signal_storm_never_deadlocks_the_loop() -> None:
    p = subprocess.Popen([sys.executable, "-c", CHILD], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "ready"
    for _ in range(600):
        os.kill(p.pid, signal.SIGUSR1)
        time.sleep(0.005)
    os.kill(p.pid, signal.SIGTERM)
    try:
        out, _ = p.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError("the loop hung under the signal storm") from None
    assert p.returncode == 0, out
    assert out.startswith("stopped"), out


def test_wait_returns_on_a_signal_or_at_the_timeout() -> None:
    before = signal.getsignal(signal.SIGUSR2)
    try:
        sig = StopSignal((signal.SIGUSR2,))
        t0 = time.monotonic()
        assert sig.wait(0.2) is False
        assert time.monotonic() - t0 >= 0.2
        os.kill(os.getpid(), signal.SIGUSR2)  # handled on this (the main) thread
        assert sig.wait(5.0) is True
        assert sig.signum == signal.SIGUSR2
    finally:
        signal.signal(signal.SIGUSR2, before)
