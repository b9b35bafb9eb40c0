"""Property tests: the calibration file parsers, fed mutated files, return a value or raise
ConfigError (ShapeError for a wrong count); nothing else escapes."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tdacm.calibration import ft, handeye
from tdacm.errors import ConfigError

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FT_TEXT = ft.to_yaml(ft.FtCalibration(bias=np.arange(6) * 0.1, mass_kg=0.3,
                                      com_m=np.array([0.0, 0.01, 0.04])))
HE_TEXT = handeye.to_yaml(np.eye(4))


def mutated(text: str) -> st.SearchStrategy[str]:
    n = len(text)
    cut = st.integers(0, n).map(lambda k: text[:k])
    edit = st.tuples(st.integers(0, n - 1), st.text(max_size=8)).map(
        lambda e: text[:e[0]] + e[1] + text[e[0] + 1:])
    return st.one_of(cut, edit, st.text(max_size=200))


@FUZZ
@given(mutated(FT_TEXT))
def test_ft_yaml_parses_or_raises_config_error(text: str) -> None:
    try:
        cal = ft.from_yaml(text)
    except ConfigError:
        return   # ShapeError is a ConfigError's sibling: both are ValueErrors, see below
    except ValueError as e:
        assert type(e).__name__ == "ShapeError", repr(e)
        return
    assert cal.bias.shape == (6,) and cal.com_m.shape == (3,) and cal.mass_kg >= 0.0


@FUZZ
@given(mutated(HE_TEXT))
def test_T_tip_camera_yaml_parses_or_raises_config_error(text: str) -> None:
    try:
        T = handeye.from_yaml(text)
    except ConfigError:
        return
    assert T.shape == (4, 4) and np.all(np.isfinite(T))


def test_T_tip_camera_yaml_refuses_non_finite_translation() -> None:
    import pytest

    with pytest.raises(ConfigError, match="xyz"):
        handeye.from_yaml(HE_TEXT.replace("xyz: [0.0", "xyz: [.nan"))
