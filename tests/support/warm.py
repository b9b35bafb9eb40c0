"""The numba kernels the suite's processes use, compiled (or loaded from the disk cache,
``__pycache__``) before any test starts a sim or a controller: the first compile costs minutes
of CPU, and the processes started later load the cache instead of racing to compile.

The actuated plant's step (``tdacm._drive_kernels``) compiles the model's step into itself, so
it costs as much as the model's own kernels: :func:`warm_all` compiles it in a second process
beside them, so that a 2-core machine (CI) compiles both at once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def warm_model() -> None:
    """The model's step, observation and camera Jacobian."""
    from tdacm.model import CoupledSystem, Inputs, SimParams

    system = CoupledSystem(SimParams.preset("seed"))
    state = system.initial_state()
    state = system.step(state, Inputs(arm_values=np.full(4, 1.0)))
    system.observe(state)
    system.camera_jacobian(state)


def warm_plant() -> None:
    """The actuated plant's compiled step and STRAIN_RATE setpoints (tdacm._drive_kernels)."""
    from tdacm.actuators import ActuatedPlant
    from tdacm.model import CoupledSystem, SimParams

    plant = ActuatedPlant(CoupledSystem(SimParams.preset("seed_probe")))
    ps = plant.initial()
    for mode in ("strain_rate", "strain_rate"):  # the second: the compiled setpoints
        ps = plant.step(plant.command(ps, mode, np.zeros(plant.system.n_q), 1e-3),
                        np.zeros(3), 0.0, 1e-3)


def warm_controllers() -> None:
    """The control law's kernels (tdacm.control._kernels) for the cores the stacks run."""
    from services.controller.service import ControllerSettings, build_core
    from tdacm.control.warm import warm_up

    for kw in ({}, {"plant_dynamics": "full", "model_preset": "seed_probe"}):
        warm_up(build_core(ControllerSettings(**kw)).params)


def warm_all() -> None:
    """All three, the plant in a child process at the same time as the rest in this one."""
    child = subprocess.Popen([sys.executable, "-c",
                              "from tests.support.warm import warm_plant; warm_plant()"],
                             cwd=REPO, stderr=subprocess.PIPE, text=True)
    try:
        warm_model()
        warm_controllers()
    finally:
        _, err = child.communicate(timeout=900)
    if child.returncode != 0:
        raise RuntimeError(f"compiling the plant's kernels failed:\n{err[-3000:]}")
