"""Presets, validation, and the dense backbone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdacm import se3
from tdacm.errors import ConfigError
from tdacm.model.params import BasisParams, SimParams
from tdacm.model.system import CoupledSystem


def test_presets_carry_the_paper_numbers():
    s, e = SimParams.preset("seed"), SimParams.preset("experiment")
    assert (s.arm.density, s.arm.young, s.arm.damping, s.arm.poisson, s.arm.radius,
            s.arm.tendon_radius, s.uav.mass) == (6450.0, 50e9, 1e9, 0.33, 1e-3, 0.02, 2.3562)
    assert (e.arm.density, e.arm.young, e.arm.length, e.arm.radius, e.arm.tendon_radius) == (
        7800.0, 207e9, 0.4, 0.9e-3, 0.01855)
    assert abs(s.arm.EI - 0.03927) < 1e-5  # FACTS: EI ~ 0.039 N m^2
    assert math.pi**2 * s.arm.EI / (4 * s.arm.length**2) < 2.5  # buckles below the set-point
    assert s.wall.k_e == 1e4 and s.dt == 1e-3


def test_yaml_round_trip_and_errors(tmp_path):
    import yaml

    p = SimParams.preset("seed").with_basis("quadratic2")
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(p.model_dump(mode="json")))
    assert SimParams.from_yaml(f) == p
    f.write_text("arm: {lenght: 0.3}\n")
    with pytest.raises(ConfigError):
        SimParams.from_yaml(f)
    with pytest.raises(ConfigError):
        SimParams.preset("nope")
    with pytest.raises(ConfigError):
        BasisParams.named("cubicle")
    with pytest.raises(ValueError):
        BasisParams(strains=("bend_q",))


def test_backbone_points_follow_the_closed_form_arc():
    p = SimParams.preset("seed").with_basis("sections2")
    S = CoupledSystem(p)
    s = S.initial_state(p_w_uav=(0, 0, 0), yaw=0.0)
    q = np.zeros(S.n_q)
    k = 2.0
    for i, lab in enumerate(S.labels):
        if lab.startswith("bend_z"):
            q[i] = k
    s = S.state_from(s, q=q)
    pts = S.backbone(s, 17)
    g_b = S.pose(s, "arm_base")
    X = np.linspace(0, p.arm.length, 17)
    ref = np.stack([np.sin(k * X) / k, (1 - np.cos(k * X)) / k, 0 * X, np.ones_like(X)], 1)
    ref_w = (g_b @ ref.T).T[:, :3]
    assert np.abs(pts - ref_w).max() < 1e-14
    assert np.allclose(pts[-1], S.pose(s, "tip")[:3, 3], atol=1e-15)
    assert np.allclose(se3.inv(g_b) @ S.node_poses(s)[0], np.eye(4))
