"""The reference service reuses one sample of Test 1's square per segment: it must publish what
``square_reference`` gives at every time, across corners and the force switch."""

from __future__ import annotations

import numpy as np
import pytest

from services.reference.service import ReferenceService, ReferenceSettings
from tdacm import buckling
from tdacm import trajectories as tj


def test_square_samples_are_reused_exactly_within_a_segment(
        monkeypatch: pytest.MonkeyPatch) -> None:
    original = tj.square_reference
    calls = []

    def counted(t: np.ndarray, **kw: float) -> tj.Reference:
        calls.append(float(t[0]))
        return original(t, **kw)

    monkeypatch.setattr(tj, "square_reference", counted)
    svc = ReferenceService.__new__(ReferenceService)  # sample() needs only its settings
    svc.settings = ReferenceSettings(scenario="square")
    svc.levels, svc._square = svc.settings.levels(), None
    ts = np.sort(np.concatenate([np.arange(0.0, 26.0, 0.01),
                                 [6.25, 12.5, 17.0, 17.0 + 1e-9, 18.75]]))
    for t in ts:
        got, want = svc.sample(float(t)), original(np.array([t]))
        for name in ("t", "s_d", "s_d_dot", "f_dn", "f_dn_dot", "T_w_cam_d"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (t, name)
    # one evaluation per segment: corners at 6.25, 12.5, 18.75 s and the force switch at 17 s
    assert len(calls) == 5, calls


def _service(**kw: object) -> ReferenceService:
    svc = ReferenceService.__new__(ReferenceService)  # sample() needs only its settings
    svc.settings = ReferenceSettings(**kw)
    svc.levels, svc._square = svc.settings.levels(), None
    lv = svc.levels
    svc.hold_force = (svc.settings.hold_force_N if svc.settings.hold_force_N is not None
                      else (lv[1] if lv else 2.5))
    return svc


def test_full_dynamics_pushes_inside_the_envelope() -> None:
    """plant_dynamics 'full': Test 1 at 0.75 x the preset's chain limit, then 0.5 N; Test 2
    between 0.2 N and that value; the printed levels otherwise."""
    f_set = 0.75 * buckling.CHAIN_LIMITS_N["seed_probe"]
    sq = _service(scenario="square", plant_dynamics="full", model_preset="seed_probe")
    assert sq.sample(3.0).f_dn[0] == pytest.approx(f_set)
    assert sq.sample(20.0).f_dn[0] == pytest.approx(0.5)
    inf = _service(scenario="infinity", plant_dynamics="full")
    f = np.array([inf.sample(t).f_dn[0] for t in np.arange(0.0, 25.0, 0.01)])
    assert f.min() == pytest.approx(0.2, abs=1e-4) and f.max() == pytest.approx(f_set, abs=1e-4)
    assert _service(scenario="hold", plant_dynamics="full").sample(1.0).f_dn[0] == (
        pytest.approx(f_set))
    assert _service(scenario="square").sample(3.0).f_dn[0] == 2.5  # as printed
    assert _service(scenario="infinity").sample(0.0).f_dn[0] == pytest.approx(2.5)
    by_hand = _service(scenario="square", plant_dynamics="full", force_levels_N=(0.3, 0.6))
    assert (by_hand.sample(1.0).f_dn[0], by_hand.sample(18.0).f_dn[0]) == (0.6, 0.3)


def test_bad_levels_are_refused() -> None:
    with pytest.raises(ValueError, match="force_levels_N"):
        ReferenceSettings(force_levels_N=(1.0, 0.5))
    with pytest.raises(ValueError, match="no chain limit"):
        ReferenceSettings(plant_dynamics="full", model_preset="nope")
