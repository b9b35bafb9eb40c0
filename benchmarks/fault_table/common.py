"""What every part of the fault table shares: thresholds, the numba warm-up, the operator's
reset, the recorder's losses, a bad wrench."""

from __future__ import annotations

import itertools
import time
from typing import Any

from schemas import force_pb2
from tests.safety.faultstack import FaultStack
from tests.support.procs import free_port

LINES_S, WRENCH_S, VEHICLE_S = 0.2, 0.02, 0.1


def warm() -> None:
    """Compile the numba kernels once before any process needs them (cached on disk)."""
    import numpy as np

    from tdacm.model import CoupledSystem, Inputs, SimParams

    s = CoupledSystem(SimParams.preset("seed"))
    st = s.step(s.initial_state(), Inputs(arm_values=np.full(4, 1.0)))
    s.observe(st)
    s.camera_jacobian(st)


def recover(stack: FaultStack, timeout_s: float = 120.0) -> float:
    """Operator resets until the supervisor says OK; returns reset -> OK (s) of the last try."""
    t, t_ok = stack.recover(timeout_s, per_try_s=1.5, source="benchmark")
    return t_ok - t


def hil_force_stack() -> tuple[FaultStack, int]:
    """The HIL force-safety stack on free ports, up, OK and past the sim's start transient on
    the F/T (which may trip once); returns it and the F/T emulator's HTTP fault port. The caller
    closes it."""
    http = free_port()
    env = {"TDACM_RDT_PORT": str(free_port()), "TDACM_RDT_TCP_PORT": str(free_port()),
           "TDACM_FT_HTTP_PORT": str(http)}
    stack = FaultStack("hil-force-safety.yaml", env)
    try:
        stack.connect()
        stack.wait_ok(300)
        time.sleep(2.0)
        recover(stack)
    except BaseException:
        stack.close()
        raise
    return stack, http


def recorder_losses(stack: FaultStack, t0: float, t1: float) -> dict[str, Any]:
    hs = [(t, m) for t, m in stack.log.get("health/recorder", t0 - 2.0) if t <= t1 + 2.0]
    if len(hs) < 2:
        return {"recorder_health_msgs": len(hs)}

    def lost(m: Any) -> int:
        return sum(int(x.drops + x.seq_gaps) for x in m.topics)

    restarts = sum(1 for (_, a), (_, b) in itertools.pairwise(hs) if b.uptime_s < a.uptime_s)
    gap = max((b[0] - a[0] for a, b in itertools.pairwise(hs)), default=0.0)
    return {"drops_and_gaps": max(0, lost(hs[-1][1]) - lost(hs[0][1])) if not restarts else None,
            "recorder_restarts": restarts, "longest_health_gap_s": round(gap, 2)}


def bad_wrench(stamp_ns: int, nan: bool) -> force_pb2.WrenchStamped:
    w = force_pb2.WrenchStamped()
    w.header.stamp_ns, w.header.frame_id = stamp_ns, "ft"
    if nan:
        w.wrench.linear.x = float("nan")
    return w
