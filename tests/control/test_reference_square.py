"""The reference service reuses one sample of Test 1's square per segment: it must publish what
``square_reference`` gives at every time, across corners and the force switch."""

from __future__ import annotations

import numpy as np
import pytest

from services.reference.service import ReferenceService, ReferenceSettings
from tdacm import trajectories as tj


def test_square_samples_are_reused_exactly_within_a_segment(
        monkeypatch: pytest.MonkeyPatch) -> None:
    original = tj.square_reference
    calls = []

    def counted(t: np.ndarray) -> tj.Reference:
        calls.append(float(t[0]))
        return original(t)

    monkeypatch.setattr(tj, "square_reference", counted)
    svc = ReferenceService.__new__(ReferenceService)  # sample() needs only its settings
    svc.settings = ReferenceSettings(scenario="square")
    svc._square = None
    ts = np.sort(np.concatenate([np.arange(0.0, 26.0, 0.01),
                                 [6.25, 12.5, 17.0, 17.0 + 1e-9, 18.75]]))
    for t in ts:
        got, want = svc.sample(float(t)), original(np.array([t]))
        for name in ("t", "s_d", "s_d_dot", "f_dn", "f_dn_dot", "T_w_cam_d"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (t, name)
    # one evaluation per segment: corners at 6.25, 12.5, 18.75 s and the force switch at 17 s
    assert len(calls) == 5, calls
