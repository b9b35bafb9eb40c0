"""run_model's diagnostic options (docs/full_dynamics.md): the feature camera, plant overrides
and the per-step hook, each checked against a computation outside the loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm import lines
from tdacm import trajectories as tr
from tdacm.experiments import scenarios as scn
from tdacm.experiments.compliant import TENDON_STRAINS, StepTaken, run_model

pytestmark = pytest.mark.slow


def _scenario():
    # every step captured and delivered at once, no noise: the hook's step is the trace's step
    sc = scn.test1_full(duration=0.15, hold_corner=True)
    return replace(sc, feature_rate=None, feature_latency=0.0, feature_noise=0.0, force_noise=0.0)


@pytest.mark.parametrize("real_camera", [False, True])
def test_features_are_the_target_seen_from_the_chosen_camera(real_camera: bool) -> None:
    steps: list[StepTaken] = []
    trace = run_model(scn.full_controller("pd_pi"), _scenario(), dynamics="full",
                      strains=TENDON_STRAINS, real_camera=real_camera, on_step=steps.append)
    assert len(steps) == trace.t.size          # one call per controlled step, in order
    assert [s.k for s in steps] == list(range(trace.t.size))
    target = tr.triangle_target()
    for st in steps[::10]:
        R = np.eye(3) if real_camera else lines.virtual_camera_rotation(st.T_w_cam, st.R_w_uav)
        np.testing.assert_array_equal(st.R_vc_cam, R)
        s = lines.rotate_lines(tr.project_target(st.T_w_cam, target), R)
        np.testing.assert_allclose(trace.E_s[st.k], lines.feature_error(trace.s_d[st.k], s), atol=1e-12)
        np.testing.assert_array_equal(st.e_s, trace.E_s[st.k])
        np.testing.assert_array_equal(st.T_w_cam[:3, 3], trace.p_cam[st.k])
    # the UAV tilts and the arm bends, so the virtual camera is not the real one
    turn = max(np.linalg.norm(st.R_vc_cam - np.eye(3)) for st in steps)
    assert (turn == 0.0) if real_camera else (turn > 1e-4)


def test_plant_overrides_move_the_wall() -> None:
    shift = 0.05  # m along the wall's normal (0, -1, 0): the wall moves 5 cm towards -y
    sc = _scenario()
    base = run_model(scn.full_controller("pd_pi"), sc, dynamics="kinematic", strains=TENDON_STRAINS)
    moved = run_model(scn.full_controller("pd_pi"), sc, dynamics="kinematic", strains=TENDON_STRAINS,
                      plant_overrides={"wall": {"point": (0.0, -shift, 0.0)}})
    # the same start, so the first step's penetration differs by the shift exactly
    assert moved.pen[0] == pytest.approx(base.pen[0] + shift, abs=1e-12)
    with pytest.raises(ValueError, match="normal"):
        run_model(scn.full_controller("pd_pi"), sc, dynamics="kinematic",
                  plant_overrides={"wall": {"normal": (0.0, 0.0, 0.0)}})
