"""Fixtures shared by every test folder. Everything runs on loopback, multicast scouting off."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from tests.support.bus import Bus
from tests.support.procs import Proc, start_router, start_service


@pytest.fixture
def zenoh_router() -> Iterator[str]:
    """A real router process on a free loopback port; yields its endpoint ``tcp/127.0.0.1:P``."""
    proc, endpoint = start_router()
    yield endpoint
    proc.stop()


@pytest.fixture
def run_service(zenoh_router: str) -> Iterator[Callable[..., Proc]]:
    """``run_service("sim", "rate_hz=500")`` starts ``tdacm run sim`` on the test router."""
    procs: list[Proc] = []

    def start(name: str, *sets: str, env: dict[str, str] | None = None,
              config: str | None = None) -> Proc:
        p = start_service(name, zenoh_router, *sets, env=env, config=config)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop()


@pytest.fixture
def bus(zenoh_router: str) -> Iterator[Bus]:
    """A typed client on the test router."""
    b = Bus(zenoh_router)
    yield b
    b.close()
