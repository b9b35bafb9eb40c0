"""`tdacm model static|simulate` through the real CLI entry point."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np


def test_static_prints_json_tip_pose_and_residual(capsys):
    from services.cli.model import main

    assert main(["static", "--basis", "constant", "--tip-moment", "0", "0", "0.01",
                 "--follower"]) == 0
    out = json.loads(capsys.readouterr().out)
    k = 0.01 / (50e9 * np.pi * 1e-12 / 4)
    L = 0.4
    ref = [np.sin(k * L) / k, (1 - np.cos(k * L)) / k, 0.0]
    assert np.allclose(out["tip_position_m"], ref, atol=1e-12)
    assert out["residual"] < 1e-12
    assert abs(out["q"]["bend_z[s0,p0]"] - k) < 1e-10 * k


def test_simulate_writes_a_trajectory(tmp_path):
    path = tmp_path / "traj.npz"
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "model", "simulate",
                        "--duration", "0.2", "--every", "5", "--out", str(path)],
                       capture_output=True, text=True, timeout=300, check=True)
    summary = json.loads(r.stdout)
    d = np.load(path)
    assert summary["steps"] == 200 and d["t"].shape == (40,)
    assert d["p_w_tip"].shape == (40, 3) and np.all(np.isfinite(d["q"]))
