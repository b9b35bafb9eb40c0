"""The transform tree of the vehicle: world -> uav -> arm_base -> tip -> camera, tip -> ft.

Each edge is the pose of the child in its parent, ``T_<parent>_<child>`` (4, 4), SI (m). The
frames (docs/notation.md, "Frames", has the table and their REP-103/105 names):

- ``world``: z up, right-handed (the sim's world; on hardware the mocap/autopilot world of
  ``world_convention``);
- ``uav``: the vehicle body, FLU (REP-103 ``base_link``);
- ``arm_base``: the arm's root section, x along the undeformed arm (``SimParams.T_uav_base``);
- ``tip``: the arm's tip section (forward kinematics of the strains ``q``: the pose recursion
  g_i = g_{i-1} exp(h_i (B q + xi*)) printed with paper eq:twist_SE3);
- ``camera``: optical, z forward, x right, y down (REP-103 ``*_optical_frame``;
  ``SimParams.T_tip_cam``);
- ``ft``: the F/T sensor, z along the tool axis (``SimParams.T_tip_ft``).

Two sources, one shape: :func:`tree_from_world` takes world poses of every frame (the sim's
truth) and :func:`tree_from_model` computes the chain from a UAV pose and arm strains through the
model (hardware: mocap + ``arm/state``). Pure: no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tdacm import se3
from tdacm.errors import ShapeError
from tdacm.model.system import CoupledSystem

Array = NDArray[np.float64]

FRAME_IDS = ("world", "uav", "arm_base", "tip", "camera", "ft")
PARENT: dict[str, str] = {"uav": "world", "arm_base": "uav", "tip": "arm_base", "camera": "tip", "ft": "tip"}
"""child -> parent of every edge, in the order the tree is published (parents first)."""


@dataclass(frozen=True)
class Edge:
    """``T`` (4, 4): the pose of ``child`` in ``parent`` (m)."""

    parent: str
    child: str
    T: Array


def _check(name: str, T: Array) -> Array:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ShapeError(f"{name}: expected a finite (4, 4) transform, got shape {T.shape}")
    return T


def tree_from_world(T_w: Mapping[str, Array]) -> tuple[Edge, ...]:
    """The edges from world poses ``T_w[frame]`` = T_world_<frame> of every frame but world:
    ``T_<parent>_<child> = T_w_parent^-1 T_w_child``."""
    missing = [f for f in PARENT if f not in T_w]
    if missing:
        raise ShapeError(f"tree_from_world: no world pose of {missing}")
    poses = {f: _check(f"T_world_{f}", T_w[f]) for f in PARENT}
    poses["world"] = np.eye(4)
    return tuple(Edge(p, c, se3.inv(poses[p]) @ poses[c]) for c, p in PARENT.items())


def tip_in_base(system: CoupledSystem, q: Array) -> Array:
    """T_arm_base_tip (4, 4) of the strain coordinates ``q`` (n_q,): the arm's forward
    kinematics (the model's compiled arm pass) with the UAV at the world origin."""
    q = np.asarray(q, dtype=float)
    if q.shape != (system.n_q,) or not np.all(np.isfinite(q)):
        raise ShapeError(f"expected finite strains of shape ({system.n_q},), got {q.shape}")
    state = system.initial_state(p_w_uav=(0.0, 0.0, 0.0), quat_w_uav=(0.0, 0.0, 0.0, 1.0), q=q, hover=False)
    g = system.node_poses(state)
    return se3.inv(g[0]) @ g[-1]


def tree_from_model(system: CoupledSystem, T_w_uav: Array, q: Array) -> tuple[Edge, ...]:
    """The edges from the UAV's world pose (4, 4) and the arm's strains ``q`` through the model:
    its ``T_uav_base``, arm kinematics, ``T_tip_cam`` and ``T_tip_ft``."""
    p = system.params
    return (
        Edge("world", "uav", _check("T_w_uav", T_w_uav)),
        Edge("uav", "arm_base", p.T_uav_base.matrix()),
        Edge("arm_base", "tip", tip_in_base(system, q)),
        Edge("tip", "camera", p.T_tip_cam.matrix()),
        Edge("tip", "ft", p.T_tip_ft.matrix()),
    )


def world_poses(edges: tuple[Edge, ...]) -> dict[str, Array]:
    """T_world_<frame> of every frame of ``edges`` (composed from the root; parents first)."""
    out: dict[str, Array] = {"world": np.eye(4)}
    for e in edges:
        if e.parent not in out:
            raise ShapeError(f"edge {e.parent} -> {e.child}: parent not reached from world")
        out[e.child] = out[e.parent] @ e.T
    return out
