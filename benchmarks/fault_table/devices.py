"""Rows measured by benchmarks of their own or on other stacks: MAVLink signing, the tendons'
watchdog (``--only mavlink``, ``--only tendons``), the buckling guard (``--only buckling``)."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tests.safety.faultstack import FaultStack

BENCHMARKS = Path(__file__).resolve().parents[1]


def mavlink_faults() -> list[dict[str, Any]]:
    """The "unsigned MAVLink command" rows: attack commands sent, obeyed (goal 0), refused and
    counted by the autopilot, and the service's own messages lost (goal 0)."""
    sys.path.insert(0, str(BENCHMARKS))
    import mavlink_signing

    return mavlink_signing.run()
def tendons_faults() -> list[dict[str, Any]]:
    """Issue 17: the tendons service SIGKILLed in contact, stopped by the ODrives' watchdog
    (benchmarks/tendons_watchdog.py: emulator + service + CAN sniffer, not under tdacm up)."""
    sys.path.insert(0, str(BENCHMARKS))
    import tendons_watchdog

    return tendons_watchdog.rows(runs=3)


def buckling_faults() -> list[dict[str, Any]]:
    """Issue 16 item 5 on the distributed stack: deploy/sim.yaml on the full dynamics
    (``TDACM_SIM_DYNAMICS=full``, seed_probe chain limit 1.085 N) with the paper's 2.5 N Test 1
    reference. The buckling guard must latch before the push; the row gives the trip's delay
    after the supervisor's first safety/state and the largest wall force (sim/truth) seen."""
    root = BENCHMARKS.parent
    stack = FaultStack(str(root / "deploy" / "sim.yaml"),
                       {"TDACM_SIM_DYNAMICS": "full", "TDACM_REC_DIR": tempfile.mkdtemp()},
                       watch=("safety/state", "sim/truth"))
    try:
        stack.connect()
        t0, _ = stack.wait_state(lambda m: True, 0.0, 300)
        t_trip, m = stack.wait_state(lambda m: m.latched, 0.0, 300)
        time.sleep(10.0)  # the sim runs on: nothing may push while latched
        f = [x.normal_force for _, x in stack.log.get("sim/truth")]
        states = [x for _, x in stack.log.get("safety/state", t_trip)]
        return [{"fault": "buckling_reference_2.5N_full_dynamics",
                 "reasons": list(m.reasons),
                 "tripped_on_buckling": any(r.startswith("buckling") for r in m.reasons),
                 "trip_after_first_state_ms": round((t_trip - t0) * 1e3, 1),
                 "stayed_latched_10s": all(x.latched for x in states),
                 "peak_wall_force_N": round(max(f, default=0.0), 3), "sim_truth_samples": len(f)}]
    finally:
        stack.close()
