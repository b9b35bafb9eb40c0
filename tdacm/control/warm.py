"""Compile the force loop's numba kernels before the loop runs (``tdacm.control._kernels``).

Numba compiles a kernel at its first call for each type signature (or loads it from its disk
cache, ``__pycache__``). Without a warm-up that call is the first wrench: seconds of compile
with no cache, a stale command the safety supervisor trips on. :func:`warm_up` runs a short
synthetic stream through a *throwaway* core with the same parameters, so every kernel meets
the very array types (read-only or not) the real core will pass it; the real core's state is
not touched, and the laws' one-entry memos (``tdacm.control.fastpath``) are matched by
identity, so what they keep from this stream is never reused.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tdacm import trajectories as trj
from tdacm.control import core as cc
from tdacm.errors import ConfigError, NumericalError, ShapeError

MS = 1_000_000


def _quat_z(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def warm_up(params: cc.CoreParams) -> int:
    """Run the stream on a new core of ``params``; returns the number of control-law steps it
    made (0: these parameters never reached the law on it, so nothing was compiled; the
    caller may say so). Pure: no clock, no I/O."""
    core = cc.ControllerCore(replace(params, auto_start=True))
    model = params.jacobian == "model"
    n_q = params.system.n_q if model else 0
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
    s_d = trj.square_reference(np.array([0.0])).s_d[0]
    p0 = np.array([0.0, -0.86, 1.0]) if model else np.array([0.0, -1 / 3, 0.0])
    sign = -1.0 if model else 1.0
    steps = 0
    try:
        core.step(cc.ReferenceEvent(0, (0, 1, 2), s_d, np.zeros(6), 0.5, 0.0, (0.0, 1.0, 0.0, -0.55)))
        core.step(cc.SafetyEvent(0, 0))
        core.step(cc.LinesEvent(0, (0, 1, 2), s))
        # in contact and out of it (both adaptation laws), a new state (J_t's terms), then
        # lines held past vision_hold_s (the held u_s, a read-only array)
        for k, f in enumerate((1.0, 1.2, 0.0, 0.0, 1.1), start=1):
            core.step(cc.VehicleEvent(k * MS, p0 + 1e-4 * k, _quat_z(np.pi / 2)))
            if model:
                core.step(cc.ArmEvent(k * MS, np.full(n_q, 1e-3 * k), np.zeros(n_q)))
            outs = core.step(cc.WrenchEvent(k * MS, np.array([0, 0, 0, 0, 0, sign * f])))
            steps += any(isinstance(o, cc.Status) and o.reason == "" for o in outs)
        t = round(params.vision_hold_s * 1e9) + 2 * MS
        if params.vision_hold_s > 0.0 and t < params.lines_timeout_s * 1e9:
            core.step(cc.VehicleEvent(t, p0, _quat_z(np.pi / 2)))
            if model:
                core.step(cc.ArmEvent(t, np.zeros(n_q), np.zeros(n_q)))
            for dt in (0, MS):
                outs = core.step(cc.WrenchEvent(t + dt, np.array([0, 0, 0, 0, 0, sign])))
                steps += any(isinstance(o, cc.Status) and o.vision_held for o in outs)
    except (ShapeError, NumericalError, ConfigError):
        pass  # these parameters cannot run this stream: the first real steps compile
    return steps
