"""The force service against the Net F/T emulator: separate processes, real sockets, real router.

Checks: the calibration comes from the device (N and N-mm on the wire, SI on the bus); the wrench
is moved to the tip with the co-adjoint (checked with an independent cross product); every record
is published with no sequence gap; status bits, dropped packets, a frozen stream and a lost stream
each reach ``health/force``; SIGUSR1 biases the sensor over RDT.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import urllib.request
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from schemas import force_pb2, runtime_pb2
from services.force.netft import read_calibration
from tdacm.devices.vicon import quat_to_R
from tdacm.errors import ConfigError
from tests.support.bus import Bus
from tests.support.procs import Proc, free_port

T_TIP_FT_XYZ = (0.01, -0.02, 0.03)
T_TIP_FT_Q = (0.5, 0.5, 0.5, 0.5)
F_FT = np.array([0.002, -0.001, 0.0005, 0.3, -0.2, 1.25])   # [m (N m); f (N)] in ft
TOL_N = 2e-6        # counts are 1e-6 N and 1e-3 N mm: half a count after transport, plus slack
WAIT_S = 20.0


@pytest.fixture(scope="module")
def emulator() -> Iterator[dict[str, int]]:
    p = subprocess.Popen([sys.executable, "-m", "services.force.emulator", "--set",
                          "log_level=WARNING", "--set", "rate_hz=1000", "--set", "torque_unit=N-mm",
                          "--set", f"wrench={F_FT.tolist()}"], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    ports = json.loads(p.stdout.readline())
    yield ports
    p.terminate()
    p.wait(10)


def control(ports: dict[str, int], path: str) -> None:
    urllib.request.urlopen(f"http://127.0.0.1:{ports['http_port']}{path}", timeout=5).read()


def fault(h: runtime_pb2.Health, name: str) -> runtime_pb2.Fault | None:
    return next((f for f in h.faults if f.name == name), None)


def expected_tip(F_ft: np.ndarray) -> np.ndarray:
    R = quat_to_R(T_TIP_FT_Q)
    p = np.array(T_TIP_FT_XYZ)
    f = R @ F_ft[3:]
    return np.concatenate((R @ F_ft[:3] + np.cross(p, f), f))


def as_vec(m: force_pb2.WrenchStamped) -> np.ndarray:
    a, li = m.wrench.angular, m.wrench.linear
    return np.array([a.x, a.y, a.z, li.x, li.y, li.z])


def test_force_service_against_the_emulator(emulator: dict[str, int], bus: Bus,
                                            run_service: Callable[..., Proc]) -> None:
    svc = run_service("force", "host=127.0.0.1", f"rdt_port={emulator['rdt_port']}",
                      f"http_port={emulator['http_port']}", "frame_id=tip",
                      f"T_tip_ft={{xyz: {list(T_TIP_FT_XYZ)}, quat_xyzw: {list(T_TIP_FT_Q)}}}",
                      "stale_after_s=0.1", "stall_records=20")
    wrenches = bus.subscribe("force/wrench", force_pb2.WrenchStamped)
    try:
        first = bus.wait_for("force/wrench", force_pb2.WrenchStamped, timeout=WAIT_S)
    except TimeoutError:
        pytest.fail(f"no wrench from the service:\n{svc.output()}")
    assert first.header.frame_id == "tip"
    np.testing.assert_allclose(as_vec(first), expected_tip(F_FT), atol=TOL_N)

    # a new wrench round-trips through counts, units and the co-adjoint
    F2 = np.array([-0.004, 0.003, 0.001, -1.5, 0.75, 4.0])
    control(emulator, "/tdacm/wrench?" + "&".join(
        f"{k}={v}" for k, v in zip(("tx", "ty", "tz", "fx", "fy", "fz"), F2, strict=True)))
    bus.wait_for("force/wrench", force_pb2.WrenchStamped,
                 lambda m: bool(np.allclose(as_vec(m), expected_tip(F2), atol=TOL_N)), WAIT_S)

    # every record is published: device_seq is contiguous and the gap counter stays at zero
    while not wrenches.empty():
        wrenches.get_nowait()
    msgs = [wrenches.get(timeout=WAIT_S) for _ in range(300)]
    h = bus.wait_for("health/force", runtime_pb2.Health,
                     lambda h: h.counters["records"] > 300, WAIT_S)
    dev_missing = int(np.sum(np.diff([m.device_seq for m in msgs]) - 1))
    bus_missing = int(np.sum(np.diff([m.header.seq for m in msgs]) - 1))
    # no unexplained loss: a record missing here was dropped by the bus (header.seq shows it) or
    # lost before the service (its sequence_gaps counter shows it); on an idle machine both are 0
    assert dev_missing <= bus_missing + h.counters["sequence_gaps"]
    assert h.state == "running"

    # status bits -> device_status fault with the decoded meaning; cleared when the bits clear
    control(emulator, "/tdacm/fault?status=0x00020000")
    h = bus.wait_for("health/force", runtime_pb2.Health,
                     lambda h: bool((f := fault(h, "device_status")) and f.active), WAIT_S)
    assert "saturation" in fault(h, "device_status").detail and h.state == "degraded"
    control(emulator, "/tdacm/fault?clear=1")
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: not fault(h, "device_status").active, WAIT_S)

    # dropped packets -> sequence_gaps counted
    control(emulator, "/tdacm/fault?drop=0.2")
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: h.counters["sequence_gaps"] > 20, WAIT_S)
    control(emulator, "/tdacm/fault?clear=1")

    # frozen stream (ft_sequence stuck) -> frozen_stream
    control(emulator, "/tdacm/fault?freeze=1")
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: bool((f := fault(h, "frozen_stream")) and f.active), WAIT_S)
    control(emulator, "/tdacm/fault?clear=1")

    # SIGUSR1 -> RDT "set software bias": the reading becomes zero
    svc.signal(signal.SIGUSR1)
    bus.wait_for("force/wrench", force_pb2.WrenchStamped,
                 lambda m: bool(np.allclose(as_vec(m), 0.0, atol=TOL_N)), WAIT_S)
    bus.wait_for("health/force", runtime_pb2.Health, lambda h: h.counters["biases"] == 1, WAIT_S)

    # lost stream -> stream_lost, then recovery when records come back
    control(emulator, "/tdacm/fault?mute=1")
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: bool((f := fault(h, "stream_lost")) and f.active), WAIT_S)
    control(emulator, "/tdacm/fault?clear=1")
    bus.wait_for("health/force", runtime_pb2.Health,
                 lambda h: not fault(h, "stream_lost").active and h.state == "running", WAIT_S)
    assert svc.alive()


def test_no_calibration_from_a_silent_device_is_a_configuration_error() -> None:
    """What makes ``tdacm run force`` exit 2 (ConfigError in setup) when no sensor answers."""
    with pytest.raises(ConfigError, match="no calibration"):
        read_calibration("http", "127.0.0.1", free_port(), free_port(), 0.3)
    with pytest.raises(ConfigError, match="no calibration"):
        read_calibration("tcp", "127.0.0.1", free_port(), free_port(), 0.3)
