"""Fault-injection table on the real distributed stacks (JSON): issue 8's "what it must show".

Two stacks under ``tdacm up`` (tests/safety/stacks/), with the supervisor at the issue's default
thresholds (lines 200 ms, wrench 20 ms, vehicle state 100 ms):

- ``sim-safety.yaml`` (sim, reference, vision, controller, recorder, safety), with the arm
  pushing on the wall at 2.5 N (the reference's ``hold`` scenario) when each fault comes, so
  every trip must RETREAT off the wall, then HOLD: NaN in a wrench,
  a clock jump (wrench stamps of a device whose clock stepped +10 s), a frozen camera stream
  (vision SIGSTOPped for 1.5 s: its token stays, its lines stop), SIGKILL of vision, SIGKILL of
  the controller (the supervisor's takeover holds), and a full disk for the recorder
  (RLIMIT_FSIZE at its current file size: EFBIG, it fails and is restarted).
- ``sim-safety.yaml`` again, for the supervisor itself (issue 17, fail closed): SIGKILL of the
  supervisor with the arm pushing at 2.5 N. Nothing trips (the supervisor is gone); every
  actuator holds once its last ``safety/state`` is older than the deadline (3 supervisor
  periods, 0.3 s), ``tdacm up`` restarts the supervisor latched (``supervisor_restarted``), and
  the loop resumes only after the operator's reset. Columns: the safe command's lag after the
  deadline (from the last ``safety/state`` the observer saw), the peak force, whether anything
  moved before the reset, data lost.
- ``hil-force-safety.yaml`` (sim -> ATI emulator -> RDT -> the real force service): 30% packet
  loss on the RDT link for 5 s, a frozen F/T (the emulator repeats one reading: the force
  service's ``frozen_stream`` fault), SIGKILL of the force service.

Per fault: detection latency (first latched ``safety/state``), time to the safe command (first
``vehicle/cmd`` hold or retreat; ``arm/cmd`` HOLD separately), the safe command's lag after the
staleness threshold (goal <= 50 ms), the peak contact force (``sim/truth.normal_force``; limit
15 N), the force at the fault, when the retreat had the probe off the wall and how the retreat
ended, whether the loop stayed stopped until the operator's reset, and data lost (recorder).
Between faults the operator resets (retried until accepted). Baseline: the time the supervisor
takes to publish OK after a reset, measured in the same run.

Issue 17's input guards (``guard_faults``, ``--only guards``): a service whose handler raises on
every sample (tests/runtime/relay_service.py beside the sim stack, in contact), a replay of
moving commands onto the live sim stack (refused; then with ``--force``, where the sim's
newer-only command inputs refuse the stale stamps), a stuck F/T value on the HIL stack.

Further parts (issue 17):
- ``supervisor``: the supervisor SIGKILLed in contact (fail closed, restart, reset);
- ``mavlink``: unsigned and wrongly signed MAVLink commands against the signed vehicle-autopilot
  link (benchmarks/mavlink_signing.py);
- ``secure``: the split deploy secured end to end (benchmarks/secure_faults.py): a forged
  ``safety/state`` OK from non-supervisor identities, and a ground partition;
- ``guards``: the input guards (``guard_faults`` below).

    python benchmarks/faults.py [--only PART] > faults.json

The parts live in benchmarks/fault_table/ (one module per part).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.fault_table.common import warm
from benchmarks.fault_table.devices import buckling_faults, mavlink_faults, tendons_faults
from benchmarks.fault_table.guards import guard_faults
from benchmarks.fault_table.sim import hil_faults, sim_faults
from benchmarks.fault_table.supervisor import supervisor_faults

__all__ = ["main", "warm"]  # warm: benchmarks/soak.py


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["sim", "supervisor", "hil", "guards", "mavlink", "secure",
                                         "tendons", "buckling"])
    args = ap.parse_args(argv)
    warm()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="tdacm-faults-") as d:
        if args.only in (None, "sim"):
            rows += sim_faults(Path(d))
        if args.only in (None, "supervisor"):
            rows += supervisor_faults(Path(d))
        if args.only in (None, "hil"):
            rows += hil_faults()
        if args.only in (None, "guards"):
            rows += guard_faults(Path(d))
        if args.only in (None, "mavlink"):
            rows += mavlink_faults()
        if args.only in (None, "secure"):  # issue 17: forged OK, ground partition (split deploy)
            from benchmarks.secure_faults import secure_faults
            rows += secure_faults(Path(d))
        if args.only in (None, "tendons"):
            rows += tendons_faults()
        if args.only in (None, "buckling"):  # issue 16 item 5: the full dynamics at 2.5 N
            rows += buckling_faults()
    print(json.dumps({"benchmark": "faults",
                      "note": "safe_cmd: first vehicle/cmd hold or retreat after the trip; the "
                              "HIL stack has no controller, there the safety/state is the safe "
                              "command (the vehicle service holds on it) and after_threshold "
                              "is measured to the trip", "host": platform.node(), "cpus": os.cpu_count(),
                      "load_1min": round(os.getloadavg()[0], 2),
                      "thresholds_ms": {"lines": 200, "wrench": 20, "vehicle_state": 100},
                      "goal_after_threshold_ms": 50, "force_limit_N": 15.0, "faults": rows},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
