"""Fixtures shared by every test folder. Everything runs on loopback, multicast scouting off."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import pytest

from tests.support.bus import Bus
from tests.support.procs import Proc, start_router, start_service


@pytest.fixture(scope="session", autouse=True)
def warm_model_kernels() -> None:
    """Compile the model's, the actuated plant's and the control law's numba kernels once,
    before any test starts a sim or a controller process (tests/support/warm.py): the first
    compile costs minutes of CPU and is cached on disk (``__pycache__``), so the processes
    started later load it instead of racing to compile."""
    from tests.support.warm import warm_all

    warm_all()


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


class SafetyOk:
    """A stand-in supervisor: ``safety/state`` OK at ``rate_hz`` on the test's router, as the
    real one publishes it (every actuator holds without a fresh one: docs/safety.md).
    ``pause()`` stops it (the actuators must then hold), ``resume()`` starts it again."""

    def __init__(self, endpoint: str, rate_hz: float = 20.0) -> None:
        from schemas import safety_pb2

        self._bus = Bus(endpoint)
        self._period = 1.0 / rate_hz
        self._msg = safety_pb2.SafetyState(level=safety_pb2.SafetyState.OK)
        self._msg.header.frame_id = "world"
        self._run = threading.Event()
        self._run.set()
        self._stop = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._loop, name="safety-ok", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(self._period):
            if self._run.is_set():
                self._msg.header.stamp_ns = time.time_ns()
                self._bus.publish("safety/state", self._msg)
                self.sent += 1

    def set_state(self, msg: object) -> None:
        """Publish this ``SafetyState`` instead (e.g. a RETREAT), at the same rate."""
        self._msg = msg  # type: ignore[assignment]

    def pause(self) -> None:
        self._run.clear()

    def resume(self) -> None:
        self._run.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._bus.close()


@pytest.fixture
def safety_ok(zenoh_router: str) -> Iterator[SafetyOk]:
    """``safety/state`` OK at 20 Hz on the test router: use it where a vehicle, tendons, sim or
    controller service is expected to move (without it they hold, by design). Twice the real
    supervisor's 10 Hz: a stall of the loaded test box shorter than 250 ms must not hold the
    actuators of a test that is not about the deadline (0.3 s)."""
    s = SafetyOk(zenoh_router)
    yield s
    s.close()


@pytest.fixture(scope="session")
def bridges_stack(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One run of the sim stack with the Foxglove and ROS 2 bridges, for both bridges' stack
    tests (tests/support/bridges_stack.py)."""
    from tests.support.bridges_stack import run_bridges_stack

    return run_bridges_stack(tmp_path_factory.mktemp("bridges"))
