"""The shell every device emulator shares (``tdacm run <device>.emulator``): with ``source:
bus`` (hardware in the loop) the emulator is a bus service, run by :func:`run_service`; with
any other source it runs standalone, on loopback, until SIGINT/SIGTERM."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from services.runtime.launch import EXIT_OK, configure_logging, settings_from_cli
from services.runtime.service import Service, run_service
from services.runtime.signals import StopSignal


def emulator_main(name: str, service: type[Service[Any]], argv: list[str] | None,
                  standalone: Callable[[Any], int], instance: str | None = None) -> int:
    """``tdacm run <name> [--config F] [--set k=v]``: the settings of ``service.settings_type``
    (or the exit status of a bad or printed configuration); ``source: bus`` runs ``service``,
    any other source ``standalone(settings)`` with logging configured (as ``instance``, by
    default ``name``). Returns the exit status."""
    s = settings_from_cli(name, service.settings_type, argv)
    if isinstance(s, int):
        return s
    if getattr(s, "source", None) == "bus":
        return run_service(service, argv)
    configure_logging(s.log_level, instance or name)
    return standalone(s)


def until_stopped(close: Callable[[], None], period_s: float = 0.5,
                  tick: Callable[[], None] | None = None, stop: StopSignal | None = None) -> int:
    """Wait for SIGINT/SIGTERM (``stop``'s handlers, or ones installed now), calling ``tick``
    every ``period_s`` s; then ``close``, also when ``tick`` raised. Returns EXIT_OK."""
    stop = stop or StopSignal()  # the handler only notes it (services/runtime/signals.py)
    try:
        while not stop.wait(period_s):
            if tick is not None:
                tick()
    finally:
        close()
    return EXIT_OK
