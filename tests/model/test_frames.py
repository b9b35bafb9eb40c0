"""The transform tree (tdacm/frames.py) against the model's forward kinematics and against an
independent integration of the strain field.

- The tree from a UAV pose and strains, composed from the root, gives the world poses that
  the model's full pass gives for the same state (``CoupledSystem.observe``: what the sim
  publishes as truth), for every frame.
- The arm edge (arm_base -> tip) equals the rod's pose ODE g' = g hat(xi* + B(X) q) integrated
  here with scipy's matrix exponential in many small steps, written from the strain field alone
  (basis_at), not from the model's compiled arm pass.
- The tree from the world poses (the sim's route) equals the tree from the model (the
  hardware's route).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from tdacm import frames, se3
from tdacm.errors import ShapeError
from tdacm.model import basis as bs
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem
from tdacm.quat import R_to_quat

POSE_TOL = 1e-9  # the same kinematics two ways: round-off only
ODE_TOL = 5e-5  # m and rad: the model's Gauss-node quadrature (4th-order Magnus between its
# nodes) against a 500-step midpoint reference, whose own error is ~1e-7 here; the model's is up
# to 1e-5 at these bends. A wrong mount, edge or order is off by centimetres


def _hat(xi: np.ndarray) -> np.ndarray:
    w, v = xi[:3], xi[3:]
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = v
    return X


def _tip_by_ode(system: CoupledSystem, q: np.ndarray, n: int = 500) -> np.ndarray:
    """T_base_tip from g' = g hat(xi(X)), midpoint strain per step, exact exponential."""
    arm = system.params.arm
    bounds = bs.section_bounds(arm)
    g = np.eye(4)
    h = arm.length / n
    for i in range(n):
        x = (i + 0.5) * h
        sec = int(np.clip(np.searchsorted(bounds, x, side="right") - 1, 0, len(bounds) - 2))
        xi = bs.XI_STAR + bs.basis_at(arm, x, sec) @ q
        g = g @ scipy.linalg.expm(h * _hat(xi))
    return g


def _close(A: np.ndarray, B: np.ndarray, tol: float) -> None:
    err = se3.log_se3(se3.inv(A) @ B)
    assert np.max(np.abs(err)) <= tol, err


@pytest.fixture(scope="module", params=["seed", "seed_probe"])
def system(request: pytest.FixtureRequest) -> CoupledSystem:
    p = SimParams.preset(request.param)
    return CoupledSystem(p.with_basis("quadratic"))


def _strains(system: CoupledSystem, rng: np.random.Generator, bend: float) -> np.ndarray:
    """Strain coordinates of a bent arm: curvatures of ``bend`` rad/m (std) and a little
    torsion, extension and shear (the arm's range: it bends, it hardly stretches)."""
    q = rng.normal(0.0, 0.01, system.n_q)
    idx = list(system.strain_coords(["bend_y", "bend_z"]))
    q[idx] = rng.normal(0.0, bend, len(idx))
    return q


def _random_state(system: CoupledSystem, rng: np.random.Generator):
    R = se3.exp_so3(rng.normal(0.0, 0.4, 3))
    q = _strains(system, rng, 2.0)
    state = system.initial_state(p_w_uav=rng.normal(0.0, 1.0, 3), quat_w_uav=R_to_quat(R), q=q)
    return state, q


def test_the_tree_composes_to_the_models_world_poses(system: CoupledSystem) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        state, q = _random_state(system, rng)
        obs = system.observe(state)
        edges = frames.tree_from_model(system, system.pose(state, "uav"), q)
        assert [(e.parent, e.child) for e in edges] == list((p, c) for c, p in frames.PARENT.items())
        got = frames.world_poses(edges)
        for name, T in (
            ("uav", obs.T_w_uav),
            ("arm_base", obs.T_w_base),
            ("tip", obs.T_w_tip),
            ("camera", obs.T_w_cam),
            ("ft", obs.T_w_ft),
        ):
            _close(got[name], T, POSE_TOL)
        # the sim's route (its truth's world poses) gives the same edges
        truth = frames.tree_from_world(
            {
                "uav": obs.T_w_uav,
                "arm_base": obs.T_w_base,
                "tip": obs.T_w_tip,
                "camera": obs.T_w_cam,
                "ft": obs.T_w_ft,
            }
        )
        for a, b in zip(truth, edges, strict=True):
            assert (a.parent, a.child) == (b.parent, b.child)
            _close(a.T, b.T, POSE_TOL)


def test_the_arm_edge_is_the_integrated_strain_field(system: CoupledSystem) -> None:
    rng = np.random.default_rng(11)
    for bend in (0.0, 0.5, 1.0):  # curvatures to ~2 rad/m: tip 6 cm off the straight line
        q = _strains(system, rng, bend)
        T = frames.tip_in_base(system, q)
        _close(T, _tip_by_ode(system, q), ODE_TOL)
    # straight arm: the tip is L along x of arm_base
    T0 = frames.tip_in_base(system, np.zeros(system.n_q))
    np.testing.assert_allclose(T0[:3, 3], [system.params.arm.length, 0.0, 0.0], atol=1e-12)


def test_bad_input_is_refused(system: CoupledSystem) -> None:
    q = np.zeros(system.n_q)
    with pytest.raises(ShapeError):
        frames.tip_in_base(system, np.full(system.n_q, np.nan))
    with pytest.raises(ShapeError):
        frames.tip_in_base(system, np.zeros(system.n_q + 1))
    with pytest.raises(ShapeError):
        frames.tree_from_model(system, np.eye(3), q)
    with pytest.raises(ShapeError, match="no world pose"):
        frames.tree_from_world({"uav": np.eye(4)})
