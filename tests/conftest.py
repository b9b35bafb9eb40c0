"""Fixtures shared by every test folder. Everything runs on loopback, multicast scouting off."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from tests.support.bus import Bus
from tests.support.procs import Proc, start_router, start_service


@pytest.fixture(scope="session", autouse=True)
def warm_model_kernels() -> None:
    """Compile the model's numba kernels once, in process, before any test starts a sim or a
    controller process: the first compile costs tens of seconds of CPU and is cached on disk
    (``__pycache__``), so the processes started later load it instead of racing to compile."""
    import numpy as np

    from tdacm.model import CoupledSystem, Inputs, SimParams

    system = CoupledSystem(SimParams.preset("seed"))
    state = system.initial_state()
    state = system.step(state, Inputs(arm_values=np.full(4, 1.0)))
    system.observe(state)
    system.camera_jacobian(state)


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
