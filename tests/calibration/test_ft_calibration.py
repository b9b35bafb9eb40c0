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


# ---------------------------------------------------------------------------- from a recording

POSE_HZ, WRENCH_HZ = 100.0, 250.0
HOLD_S, MOVE_S = 1.0, 0.5
R_TIP_FT = Rotation.from_quat([0.5, 0.5, 0.5, 0.5]).as_matrix()   # ForceSettings' default


def _streams(R_holds: np.ndarray, rng: np.random.Generator):
    """Tip held at each of ``R_holds`` (sensor orientations) for HOLD_S, slerping between them
    in MOVE_S: ``(t_pose, R_world_ft, t_wrench, W)``."""
    keys = Rotation.from_matrix(R_holds)
    seg = HOLD_S + MOVE_S
    T = len(R_holds) * seg - MOVE_S

    def R_at(t: np.ndarray) -> np.ndarray:
        k = np.minimum((t // seg).astype(int), len(R_holds) - 1)
        u = np.clip((t - k * seg - HOLD_S) / MOVE_S, 0.0, 1.0)
        out = []
        for ki, ui in zip(k, u, strict=True):
            if ui == 0.0 or ki == len(R_holds) - 1:
                out.append(keys[ki].as_matrix())
            else:
                rel = (keys[ki].inv() * keys[ki + 1]).as_rotvec()
                out.append((keys[ki] * Rotation.from_rotvec(ui * rel)).as_matrix())
        return np.stack(out)

    tp = np.arange(0.0, T, 1.0 / POSE_HZ)
    tw = np.arange(0.0, T, 1.0 / WRENCH_HZ)
    W = _samples(R_at(tw), rng)
    return tp, R_at(tp), tw, W


def test_rest_samples_finds_the_holds_and_skips_the_moves() -> None:
    rng = np.random.default_rng(21)
    R_holds = _orientations(rng, 6)
    tp, R, tw, W = _streams(R_holds, rng)
    Rs, Ws = ft.rest_samples(tw, W, tp, R, min_rest_s=0.5)
    assert len(Rs) == 6
    for Ri, Rh in zip(Rs, R_holds, strict=True):
        assert np.abs(Ri - Rh).max() < 1e-9
    fit = ft.solve_ft(Rs, Ws)
    assert abs(fit.calibration.mass_kg / TRUE.mass_kg - 1.0) < MASS_REL_TOL
    assert np.linalg.norm(fit.calibration.com_m - TRUE.com_m) < COM_TOL_M
    # spells shorter than asked for give no sample
    assert len(ft.rest_samples(tw, W, tp, R, min_rest_s=2.0)[0]) == 0


def _write_log(path, tp, R_world_ft, tw, W, frame_id: str = "ft") -> None:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    from schemas import force_pb2
    from services.recorder.writer import McapFileSink, Recorder

    T0 = 5_000_000_000
    items = [(t, "p", i) for i, t in enumerate(tp)] + [(t, "w", i) for i, t in enumerate(tw)]
    items.sort()
    rec = Recorder(McapFileSink(path))
    for n, (t, kind, i) in enumerate(items, start=1):
        ns = T0 + round(t * 1e9)
        if kind == "p":
            m = FrameTransforms()
            tf = m.transforms.add(parent_frame_id="world", child_frame_id="tip")
            q = Rotation.from_matrix(R_world_ft[i] @ R_TIP_FT.T).as_quat()
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
            rec.offer("tdacm/acm1/mocap/pose", "mocap/pose", "foxglove.FrameTransforms",
                      m.SerializeToString(), ns, n)
        else:
            w = force_pb2.WrenchStamped()
            w.header.stamp_ns, w.header.frame_id = ns, frame_id
            a, li = w.wrench.angular, w.wrench.linear
            a.x, a.y, a.z, li.x, li.y, li.z = (float(v) for v in W[i])
            rec.offer("tdacm/acm1/force/wrench", "force/wrench", "tdacm.v1.WrenchStamped",
                      w.SerializeToString(), ns, n)
    rec.close()


def test_cli_from_a_recording(tmp_path, capsys) -> None:
    rng = np.random.default_rng(22)
    tp, R, tw, W = _streams(_orientations(rng, 7), rng)
    log_path, out = tmp_path / "run.mcap", tmp_path / "ft.yaml"
    _write_log(log_path, tp, R, tw, W)
    assert main(["ft", "--log", str(log_path), "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_samples"] == 7
    cal = ft.from_yaml(out.read_text())
    assert abs(cal.mass_kg / TRUE.mass_kg - 1.0) < MASS_REL_TOL
    assert np.linalg.norm(cal.com_m - TRUE.com_m) < COM_TOL_M


def test_cli_from_a_recording_refuses_one_orientation_and_the_tip_frame(tmp_path, capsys) -> None:
    rng = np.random.default_rng(23)
    tp, R, tw, W = _streams(np.repeat(_orientations(rng, 1), 4, axis=0), rng)
    log_path, out = tmp_path / "run.mcap", tmp_path / "ft.yaml"
    _write_log(log_path, tp, R, tw, W)
    assert main(["ft", "--log", str(log_path), "--out", str(out)]) == 2
    # one orientation held throughout is one long spell at rest: one sample
    assert "expected at least 3 samples" in capsys.readouterr().err and not out.exists()
    _write_log(log_path, tp, R, tw, W, frame_id="tip")
    assert main(["ft", "--log", str(log_path), "--out", str(out)]) == 2
    assert "frame_id: ft" in capsys.readouterr().err and not out.exists()


def test_guided_capture_keeps_distinct_steady_holds_only() -> None:
    rng = np.random.default_rng(30)
    cap = ft.GuidedCapture(wanted=3, hold_s=0.5, min_angle_deg=20.0)
    R_a = np.eye(3)
    R_near = Rotation.from_euler("x", 10, degrees=True).as_matrix()   # 10 deg: too close
    R_b = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    R_c = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    t = 0.0
    states = []

    def hold(R: np.ndarray, seconds: float, shake_N: float = 0.0) -> None:
        nonlocal t
        for _ in range(int(seconds * 200)):
            t += 0.005
            cap.add_pose(t, R)
            W = TRUE.bias + ft.gravity_wrench(TRUE, R) + rng.normal(0, 0.01, 6)
            W[3:] += shake_N * np.sin(40 * t)
            cap.add_wrench(t, W)
            states.append(cap.step(t).state)

    hold(R_a, 1.0)
    assert cap.step(t).kept == 1 and "kept" in states
    hold(R_near, 1.0)
    assert cap.step(t).state == "too_close" and cap.step(t).kept == 1
    hold(R_b, 1.0, shake_N=1.0)
    assert cap.step(t).state == "unsteady" and cap.step(t).kept == 1
    hold(R_c, 1.0)
    hold(R_b, 1.0)
    assert cap.step(t).state == "done"
    R, W = cap.samples()
    assert len(R) == 3 and W.shape == (3, 6)
    assert np.allclose(R[1], R_c) and np.allclose(R[2], R_b)


def test_guided_capture_recovers_from_a_shaken_start_and_lagging_wrenches() -> None:
    # wrenches 0.3 s behind the poses (a loaded bus), and the first 0.3 s of each hold shaken:
    # the window that decides is the last hold_s, so each hold is kept, with its own wrench
    rng = np.random.default_rng(31)
    lag_s, hold_s = 0.3, 0.5
    cap = ft.GuidedCapture(wanted=3, hold_s=hold_s, min_angle_deg=20.0)
    Rs = [Rotation.from_euler(ax, a, degrees=True).as_matrix()
          for ax, a in (("x", 0), ("x", 90), ("y", 90))]
    t, k0, n = 0.0, 0, int(1.2 * 200)
    poses = [R for R in Rs for _ in range(n)]
    for k in range(len(poses) + int(lag_s * 200)):
        t += 0.005
        if k < len(poses):
            cap.add_pose(t, poses[k])
        j = k - int(lag_s * 200)  # the wrench the sensor felt lag_s ago
        if j >= 0:
            R = poses[min(j, len(poses) - 1)]
            W = TRUE.bias + ft.gravity_wrench(TRUE, R) + rng.normal(0, 0.01, 6)
            if j % n < 0.3 * 200:
                W[3:] += 1.0 * np.sin(40 * t)
            cap.add_wrench(t, W)
        k0 = max(k0, cap.step(t).kept)
    R, W = cap.samples()
    assert k0 == 3 and len(R) == 3
    for Rk, Wk in zip(R, W, strict=True):
        # within the steady rule (force std <= 0.2 N): a window may keep a little of the shake
        np.testing.assert_allclose(Wk, TRUE.bias + ft.gravity_wrench(TRUE, Rk), atol=0.06)

