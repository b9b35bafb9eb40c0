"""The PX4-like / ArduPilot-like autopilot emulator in its own process, for tests and benchmarks
(``tdacm run vehicle.emulator``: loopback UDP, its port on the first stdout line, its counters on
the last)."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any


class VehicleEmulator:
    """``tdacm run vehicle.emulator`` with ``sets`` (``--set`` overrides), until ``close()``."""

    def __init__(self, *sets: str) -> None:
        argv = [sys.executable, "-m", "services.cli.main", "run", "vehicle.emulator",
                "--log-level", "WARNING", *[a for s in sets for a in ("--set", s)]]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"emulator did not start: rc={self.proc.wait(5)}")
        self.info: dict[str, Any] = json.loads(line)
        self.counters: dict[str, int] | None = None
        self.returncode: int | None = None  # its exit status, once closed

    @property
    def port(self) -> int:
        """Its UDP port on 127.0.0.1."""
        return int(self.info["port"])

    def close(self) -> dict[str, int]:
        """Stop it (once; SIGTERM unless it has exited); its counters, from its last stdout line
        (empty if it printed none). Its exit status is then in ``returncode``."""
        if self.counters is None:
            if self.proc.poll() is None:
                self.proc.terminate()
            assert self.proc.stdout is not None
            lines = self.proc.stdout.read().strip().splitlines()
            self.returncode = self.proc.wait(10)
            self.counters = json.loads(lines[-1])["counters"] if lines else {}
        return self.counters
