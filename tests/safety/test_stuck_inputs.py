"""A stuck sensor on the real distributed stack: its transport lives on, only its values stop.

F/T: the ATI emulator (RDT over UDP, with a Nano17's noise) -> the real force service -> the
supervisor. The emulator's ``stuck`` fault holds the reading exactly while ``rdt_sequence`` and
``ft_sequence`` advance, so the force service sees nothing wrong (no frozen_stream, no gap) and
the wrench stays fresh: the supervisor's stuck-at check must trip, refuse the reset while it
lasts, and accept it once the sensor moves again.

Camera: the MJPEG camera emulator -> the real vision service -> the supervisor. The emulator's
``stuck`` fault re-sends one JPEG with an advancing frame index: identical features on every
frame, stamps fresh.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator

import pytest

from schemas import runtime_pb2, safety_pb2
from tests.support.bus import Bus
from tests.support.procs import Proc
from tests.support.safety_state import next_state, reset

OK = safety_pb2.SafetyState.OK
WAIT_S = 60.0


def _emulator(module: str, *sets: str) -> Iterator[dict[str, int]]:
    args = [sys.executable, "-m", module, "--set", "log_level=WARNING"]
    for s in sets:
        args += ["--set", s]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    ports = json.loads(p.stdout.readline())
    yield ports
    p.terminate()
    p.wait(10)


@pytest.fixture
def ft_emulator() -> Iterator[dict[str, int]]:
    # 5000 counts = 5 mN (counts_per_force 1e6): the sim's and a Nano17's noise
    yield from _emulator("services.force.emulator", "rate_hz=1000", "noise_counts=5000",
                         "wrench=[0, 0, 0, 0, 0, 1.5]")


@pytest.fixture
def camera_emulator() -> Iterator[dict[str, int]]:
    yield from _emulator("services.vision.camera_emulator", "fps=10")


def http(port: int, path: str) -> None:
    urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5).read()


def _stuck_trip_and_reset(bus: Bus, set_stuck: Callable[[bool], None], topic: str,
                          safety: Proc) -> safety_pb2.SafetyState:
    states = bus.subscribe("safety/state", safety_pb2.SafetyState)
    next_state(states, lambda m: m.level == OK and not m.latched, WAIT_S)
    time.sleep(2.0)  # a healthy stream, watched for a while: no trip
    seen = []
    while not states.empty():
        seen.append(states.get())
    assert seen and not any(m.latched for m in seen), [list(m.reasons) for m in seen[-3:]]
    set_stuck(True)
    t = time.monotonic()
    st = next_state(states, lambda m: m.latched, WAIT_S)
    detect_s = time.monotonic() - t
    assert any(f"stuck {topic}" in r for r in st.reasons), st.reasons
    assert st.level != OK
    reset(bus)  # refused while it is stuck
    refused = next_state(states, lambda m: any("reset refused" in r for r in m.reasons), 20)
    assert refused.latched and any(f"stuck {topic}" in r for r in refused.reasons), refused
    h = bus.wait_for("health/safety", runtime_pb2.Health, lambda h: any(
        f.name == "stuck_stream" and f.active and f.count >= 1 for f in h.faults), timeout=20)
    assert h.counters[f"stuck.{topic}"] >= 1
    set_stuck(False)
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:  # moving again: the reset is accepted
        reset(bus)
        try:
            next_state(states, lambda m: m.level == OK and not m.latched, 2.0)
            break
        except TimeoutError:
            continue
    else:
        raise AssertionError(f"no OK after the sensor moved again\n{safety.output()[-3000:]}")
    print(f"\n{topic} stuck: tripped {detect_s * 1e3:.0f} ms after the fault (observer time)")
    return st


def test_a_stuck_ft_value_with_an_advancing_sequence_trips(
        ft_emulator: dict[str, int], bus: Bus, run_service: Callable[..., Proc]) -> None:
    force = run_service("force", f"rdt_port={ft_emulator['rdt_port']}",
                        f"http_port={ft_emulator['http_port']}",
                        f"tcp_port={ft_emulator['tcp_port']}", "health_period_s=0.2")
    safety = run_service("safety", "watch=[force/wrench]", "required_services=[force]",
                         "wrench_timeout_s=0.3", "silence_factor=4")

    def stuck(on: bool) -> None:
        http(ft_emulator["http_port"], f"/tdacm/fault?stuck={int(on)}")

    st = _stuck_trip_and_reset(bus, stuck, "force/wrench", safety)
    assert any("held exactly" in r for r in st.reasons), st.reasons
    # the device link saw nothing wrong: the sequences advanced, nothing froze or went stale
    h = bus.wait_for("health/force", runtime_pb2.Health, timeout=10)
    assert not any(f.active for f in h.faults if f.name in ("frozen_stream", "stream_lost")), h
    assert force.alive()


def test_a_stuck_camera_frame_trips(camera_emulator: dict[str, int], bus: Bus,
                                    run_service: Callable[..., Proc]) -> None:
    port = camera_emulator["port"]
    run_service("vision", "source=http", f"url=http://127.0.0.1:{port}/stream.mjpg",
                "reference=first_frame")
    safety = run_service("safety", "watch=[vision/lines]", "required_services=[vision]",
                         "lines_timeout_s=3.0", "stuck_lines_exact_frames=10")

    def stuck(on: bool) -> None:
        http(port, f"/tdacm/fault?stuck={int(on)}")

    _stuck_trip_and_reset(bus, stuck, "vision/lines", safety)
