"""F/T bias and tool load (tdacm.calibration.ft) on synthetic samples, and `tdacm calibrate ft`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.cli.calibrate import main
from tdacm.calibration import ft
from tdacm.errors import CalibrationError, ConfigError

MASS_REL_TOL = 0.02
"""The issue's bar: tool mass within 2 %."""
COM_TOL_M = 2e-3
"""The issue's bar: centre of mass within 2 mm."""
EXACT_TOL = 1e-9
"""Noise-free samples: the least-squares solution is exact to round-off (N, kg, m)."""
FORCE_NOISE_N = 0.05
TORQUE_NOISE_NM = 0.002
"""Sensor noise per sample (1 sigma), an ATI Mini45 averaged over ~0.1 s is well below this."""

TRUE = ft.FtCalibration(bias=np.array([0.012, -0.031, 0.004, 1.7, -0.8, 3.2]), mass_kg=0.35,
                        com_m=np.array([0.004, -0.012, 0.045]))


def _orientations(rng: np.random.Generator, n: int) -> np.ndarray:
    return Rotation.random(n, random_state=rng).as_matrix()


def _samples(R: np.ndarray, rng: np.random.Generator | None, cal: ft.FtCalibration = TRUE
             ) -> np.ndarray:
    W = np.stack([cal.bias + ft.gravity_wrench(cal, Ri) for Ri in R])
    if rng is not None:
        W[:, :3] += rng.normal(0.0, TORQUE_NOISE_NM, (len(R), 3))
        W[:, 3:] += rng.normal(0.0, FORCE_NOISE_N, (len(R), 3))
    return W


def test_noise_free_samples_give_the_exact_calibration() -> None:
    R = _orientations(np.random.default_rng(0), 6)
    fit = ft.solve_ft(R, _samples(R, None))
    c = fit.calibration
    assert abs(c.mass_kg - TRUE.mass_kg) < EXACT_TOL
    assert np.abs(c.com_m - TRUE.com_m).max() < EXACT_TOL
    assert np.abs(c.bias - TRUE.bias).max() < EXACT_TOL
    assert fit.residual_N < EXACT_TOL and fit.residual_Nm < EXACT_TOL


@pytest.mark.parametrize("seed", range(5))
def test_noisy_samples_meet_the_issue_bars(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = _orientations(rng, 12)
    fit = ft.solve_ft(R, _samples(R, rng))
    c = fit.calibration
    assert abs(c.mass_kg / TRUE.mass_kg - 1.0) < MASS_REL_TOL
    assert np.linalg.norm(c.com_m - TRUE.com_m) < COM_TOL_M
    assert np.abs(c.bias[3:] - TRUE.bias[3:]).max() < 4 * FORCE_NOISE_N
    # the residual estimates the noise: 10 unknowns from 72 values leave 62 degrees of freedom
    assert 0.6 * FORCE_NOISE_N < fit.residual_N < 1.2 * FORCE_NOISE_N
    assert fit.condition < 20.0


def test_compensation_removes_bias_and_weight_in_a_new_orientation() -> None:
    rng = np.random.default_rng(7)
    R = _orientations(rng, 8)
    cal = ft.solve_ft(R, _samples(R, None)).calibration
    R_new = _orientations(rng, 1)[0]
    F_ext = np.array([0.01, 0.02, -0.03, 0.5, -1.0, 2.0])
    F_meas = TRUE.bias + ft.gravity_wrench(TRUE, R_new) + F_ext
    assert np.abs(ft.compensate(cal, R_new, F_meas) - F_ext).max() < EXACT_TOL


def test_gravity_wrench_of_a_tool_hanging_straight_down() -> None:
    # sensor z down in world (tool below it along +z_ft): the weight pulls along +z_ft and a
    # centre of mass on the z axis makes no torque
    R = np.diag([1.0, -1.0, -1.0])
    cal = ft.FtCalibration(bias=np.zeros(6), mass_kg=0.5, com_m=np.array([0.0, 0.0, 0.1]))
    W = ft.gravity_wrench(cal, R)
    assert np.allclose(W, [0, 0, 0, 0, 0, 0.5 * 9.81], atol=EXACT_TOL)
    # a centre of mass 0.1 m along x_ft: torque m g 0.1 about -y_ft (r x f = x x z = -y)
    cal = ft.FtCalibration(bias=np.zeros(6), mass_kg=0.5, com_m=np.array([0.1, 0.0, 0.0]))
    assert np.allclose(ft.gravity_wrench(cal, R)[:3], [0, -0.5 * 9.81 * 0.1, 0], atol=EXACT_TOL)


@pytest.mark.parametrize("case", ["one orientation", "two orientations", "within 2 deg",
                                  "too few"])
def test_degenerate_sets_are_refused(case: str) -> None:
    rng = np.random.default_rng(3)
    if case == "one orientation":
        R = np.repeat(_orientations(rng, 1), 8, axis=0)
    elif case == "two orientations":
        R = np.repeat(_orientations(rng, 2), 4, axis=0)
    elif case == "within 2 deg":
        R0 = Rotation.random(random_state=rng)
        small = Rotation.from_rotvec(rng.normal(0, 1, (8, 3)) * math.radians(1.0))
        R = (R0 * small).as_matrix()
    else:
        R = _orientations(rng, 2)
    with pytest.raises(CalibrationError, match=r"orientations|samples"):
        ft.solve_ft(R, _samples(R, rng))


def test_yaml_round_trip_and_bad_files() -> None:
    text = ft.to_yaml(TRUE)
    back = ft.from_yaml(text)
    assert back.mass_kg == TRUE.mass_kg
    assert np.array_equal(back.bias, TRUE.bias) and np.array_equal(back.com_m, TRUE.com_m)
    with pytest.raises(ConfigError, match="unknown keys"):
        ft.from_dict({**ft.to_dict(TRUE), "masss": 1.0})
    with pytest.raises(ConfigError, match="missing"):
        ft.from_dict({"bias": [0] * 6})
    with pytest.raises(ValueError, match="6 values"):
        ft.from_dict({**ft.to_dict(TRUE), "bias": [0] * 5})


def _write_samples(path, R: np.ndarray, W: np.ndarray) -> None:
    path.write_text(json.dumps([{"R_world_ft": r.tolist(), "wrench": w.tolist()}
                                for r, w in zip(R, W, strict=True)]))


def test_cli_writes_ft_yaml_and_prints_the_issue_keys(tmp_path, capsys) -> None:
    rng = np.random.default_rng(11)
    R = _orientations(rng, 10)
    samples, out = tmp_path / "samples.json", tmp_path / "ft.yaml"
    _write_samples(samples, R, _samples(R, rng))
    assert main(["ft", "--samples", str(samples), "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert {"bias", "mass_kg", "com_m", "residual_N", "n_samples"} <= set(r)
    assert r["n_samples"] == 10
    cal = ft.from_yaml(out.read_text())
    assert cal.mass_kg == r["mass_kg"] and cal.com_m.tolist() == r["com_m"]
    assert abs(cal.mass_kg / TRUE.mass_kg - 1.0) < MASS_REL_TOL
    # human-readable without --json
    assert main(["ft", "--samples", str(samples), "--out", str(out)]) == 0
    assert "tool mass 0.3" in capsys.readouterr().out


def test_cli_refuses_a_single_orientation_and_writes_nothing(tmp_path, capsys) -> None:
    rng = np.random.default_rng(12)
    R = np.repeat(_orientations(rng, 1), 6, axis=0)
    samples, out = tmp_path / "samples.json", tmp_path / "ft.yaml"
    _write_samples(samples, R, _samples(R, rng))
    assert main(["ft", "--samples", str(samples), "--out", str(out), "--json"]) == 2
    err = capsys.readouterr().err
    assert "do not span gravity" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [samples]


def test_cli_rejects_malformed_samples(tmp_path, capsys) -> None:
    samples, out = tmp_path / "samples.json", tmp_path / "ft.yaml"
    samples.write_text(json.dumps([{"R_world_ft": np.eye(3).tolist(), "wrench": [0, 0, 0]}]))
    assert main(["ft", "--samples", str(samples), "--out", str(out)]) == 2
    assert "6 wrench values" in capsys.readouterr().err and not out.exists()
