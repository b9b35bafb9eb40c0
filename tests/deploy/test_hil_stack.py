"""Hardware in the loop (issue 6): ``tdacm up deploy/hil.yaml``, until 13 s of sim time, runs
the device services unchanged against the sim serving their protocols through the emulators
(RDT/UDP + HTTP, Vicon UDP, ODrive CAN over socketcand, PX4 MAVLink, MJPEG over HTTP) and the
same closed loop works: Test 1's 2.5 N phase holds contact and the view as deploy/sim.yaml does.

Every port is a free one of this run, so the test never touches a real device's address. The
log is scored with the status put on sim time (``status_clock="wall"``: the devices stamp with
the wall clock, the sim slips behind it on a loaded machine).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from schemas import sim_pb2
from services.experiments.score import read_log, score_log
from tests.support.bus import Bus
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

SIM_S = 13.0
"""s of sim time each run records: past the 12.5 s corner, so that the steady-state window
before it is whole. The stack stops (SIGTERM) once ``sim/truth`` has covered that much."""
RUN_CAP_S = 75.0
"""s of ``tdacm up --for`` at most. A fixed 25 s launch left 9.5-13 s of sim time on the hosts
of 2026-12-15, but 3-8 s on the slower host of 2026-12-22, where the sim in this 16-process
stack ran at 0.3-0.5 x real time (the code of 68b17a7 as well: 2.7-5.2 s), so the run now lasts
until the sim has reached SIM_S instead of a fixed wall time."""
F_D = 2.5              # N, Test 1 before the switch at 17 s
FORCE_REL_TOL = 0.20
"""Mean contact force over the last 2 s before the corner against the 2.5 N set-point.
deploy/sim.yaml holds it within 10 % of its in-process twin (tests/deploy/test_sim_test1.py);
through the protocols the loop is 2-3 times longer (UAV path 20-30 ms: setpoints at 100 Hz over
MAVLink, the autopilot's 200 Hz output) and the arm bends only: eleven runs of 2026-12-15
gave 2.20-2.58 N."""
FORCE_RMSE_SIM = 0.36
"""Force RMSE (N, time) of deploy/sim.yaml over the same first 12.45 s (0.358-0.363 in two runs;
0.36-0.44 with its controller on the bending strains as here)."""
FORCE_RMSE_REL = 3.0
"""HIL runs gave 0.41-0.77 N with 20 ms of delay compensation (0.75-1.19 N with 40 ms, which
over-compensates, and 1.0-1.3 N with none). On a slower host (thread wake-ups 3x dearer, both
cores 190 % busy) they gave 1.26-2.32 N at the aircraft's 5 mm/s closing speed, and 0.88-1.27 N at
hil.yaml's 2 mm/s (docs/control.md 11)."""
CORNER_S = 12.5        # the square's third corner (s_d steps every 6.25 s)
E_S_MAX = 0.01         # Test 1's steady state, as deploy/sim.yaml
VISION_RMSE_SIM = 0.039
"""Vision RMSE (||e_s||, time) of deploy/sim.yaml over the same first 12.4 s (0.036-0.039 in
three runs; 0.043 with its controller restricted to the bending strains as here)."""
VISION_RMSE_REL = 1.5
"""HIL runs gave 0.033-0.050 over their 12-13 s: the features come through JPEG over HTTP at
15 fps, later and more irregular than over Zenoh, and the bending-only arm tracks the corners
more slowly."""
ATTEMPTS = 5
"""Sixteen processes share the 2-core machine: the scheduler now and then stalls a stream past
the supervisor's threshold or lets a force spike pass 15 N, and a run that tripped is a miss.
With the 2-core profile and 20 ms of delay compensation, eleven runs of 2026-12-15 (four beside
a half-busy extra process) met every tolerance; earlier that day, with 40 ms and a busier
machine, three of six did, and with the first profile every run of a CI job tripped. Every run
must exit cleanly."""
START_TIMEOUT_S = 240.0


def _ports() -> dict[str, str]:
    names = ("TDACM_PORT", "TDACM_RDT_PORT", "TDACM_RDT_TCP_PORT", "TDACM_FT_HTTP_PORT",
             "TDACM_VICON_PORT", "TDACM_CAN_PORT", "TDACM_MAVLINK_PORT", "TDACM_MJPEG_PORT")
    ports: set[int] = set()
    while len(ports) < len(names):
        ports.add(free_port())
    return dict(zip(names, (str(p) for p in sorted(ports)), strict=True))


def _run(out: Path) -> tuple[Path, list[str]]:
    out.mkdir(parents=True)
    ports = _ports()
    # the 2-core rate profile: this box cannot carry the devices' own rates (deploy/hil.yaml)
    up = Proc(tdacm_argv("up", str(REPO / "deploy" / "hil.yaml"), "--env-file",
                         str(REPO / "deploy" / "hil-2core.env"), "--for", str(int(RUN_CAP_S))),
              env={**ports, "TDACM_REC_DIR": str(out)}, cwd=REPO)
    _until_sim_time(up, f"tcp/127.0.0.1:{ports['TDACM_PORT']}")
    up.signal(signal.SIGTERM)
    rc = up.wait(60)
    text = up.output()
    assert rc == 0, text[-3000:]
    end = max(text.find("signal 15: stopping"), text.find("elapsed: stopping"))
    assert end > 0, text[-3000:]
    # the supervisor's latched decisions while the loop ran (services leaving at the stop are
    # its job to report, not a fault of the run)
    trips = [ln for ln in text[:end].splitlines() if "(latched)" in ln]
    (log,) = out.glob("hil_*.mcap")
    return log, trips


def _until_sim_time(up: Proc, endpoint: str) -> None:
    """Return once ``sim/truth`` has covered SIM_S of sim time, the launch has ended, or
    START_TIMEOUT_S + RUN_CAP_S have passed (the scoring then says what was missing)."""
    deadline = time.monotonic() + START_TIMEOUT_S + RUN_CAP_S
    bus = None
    while bus is None and up.alive() and time.monotonic() < deadline:
        try:  # the launcher's router comes up first
            bus = Bus(endpoint)
        except Exception:
            time.sleep(0.5)
    if bus is None:
        return
    try:
        truth = bus.subscribe("sim/truth", sim_pb2.SimTruth)
        first = last = None
        while up.alive() and time.monotonic() < deadline:
            while not truth.empty():
                stamp = truth.get_nowait().header.stamp_ns
                first = stamp if first is None else first
                last = stamp
            if first is not None and last is not None and (last - first) * 1e-9 >= SIM_S:
                return
            time.sleep(0.2)
    finally:
        bus.close()


def _misses(log: Path) -> tuple[list[str], dict[str, object]]:
    """The steady state over the last 2 s before the step of s_d at 12.5 s (or before the end)
    and the vision RMSE up to there."""
    stamps = [m.header.stamp_ns for m in read_log(log)["truth"]]
    end = min((max(stamps) - min(stamps)) * 1e-9, CORNER_S - 0.05)
    # every sample is in the 2.5 N phase (the force switch is at 17 s): 'before' = the window
    res = score_log(log, t_switch=end, status_clock="wall", duration=end)
    misses = []
    if not end > 10.0:
        misses.append(f"only {end:.1f} s of sim time")
    if not res["e_s_norm_before"] < E_S_MAX:
        misses.append(f"||e_s|| {res['e_s_norm_before']:.4f} >= {E_S_MAX}")
    if not abs(res["f_n_before_N"] - F_D) / F_D < FORCE_REL_TOL:
        misses.append(f"f_n {res['f_n_before_N']:.2f} N not within {FORCE_REL_TOL:.0%} of {F_D}")
    if not res["force_rmse_time_N"] < FORCE_RMSE_REL * FORCE_RMSE_SIM:
        misses.append(f"force RMSE {res['force_rmse_time_N']:.3f} N >= {FORCE_RMSE_REL} x "
                      f"sim.yaml's {FORCE_RMSE_SIM}")
    if not res["vision_rmse_time"] < VISION_RMSE_REL * VISION_RMSE_SIM:
        misses.append(f"vision RMSE {res['vision_rmse_time']:.4f} >= {VISION_RMSE_REL} x "
                      f"sim.yaml's {VISION_RMSE_SIM}")
    return misses, res


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_hil_stack_closes_the_loop_through_the_device_protocols(tmp_path: Path) -> None:
    tried: list[object] = []
    for i in range(ATTEMPTS):
        log, trips = _run(tmp_path / f"run{i}")
        if trips:
            tried.append((["tripped"], trips))
            continue
        misses, res = _misses(log)
        if not misses:
            return
        tried.append((misses, res))
    raise AssertionError(f"no run of {ATTEMPTS} within tolerance: {tried}")
