"""Dynamics: M SPD, M_dot - 2C skew, C nu consistency, energy conservation (DOP853 on the
model's own equations of motion), and the pure-numpy path against the compiled one."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem, Inputs

SKEW_TOL = 1e-7
"""relative to |C|: central differences of M along the motion, step 1e-6."""
ENERGY_DRIFT_MAX = 1e-6


def _free(basis="linear", strains=None, damping=0.0) -> CoupledSystem:
    p = SimParams.preset("seed").with_basis(basis)
    arm = {**p.arm.model_dump(), "damping": damping, "tip_mass": 0.02,
           "tip_inertia": (1e-6, 2e-6, 3e-6)}
    if strains is not None:
        arm["basis"] = {**arm["basis"], "strains": strains}
    p = p.updated(arm=arm, gravity=(0.0, 0.0, 0.0), wall={"enabled": False})
    return CoupledSystem(p, uav_control=False)


def _state(S, rng, qs=2.0):
    q = rng.normal(size=S.n_q) * qs
    for i, lab in enumerate(S.labels):
        if lab.startswith(("extension", "shear")):
            q[i] *= 1e-3
    s = S.initial_state(p_w_uav=rng.normal(size=3),
                        quat_w_uav=Rotation.random(random_state=int(rng.integers(1 << 30)))
                        .as_quat(), q=q)
    return S.state_from(s, eta_uav=rng.normal(size=6), q_dot=rng.normal(size=S.n_q))


@pytest.mark.parametrize("basis", ["constant", "quadratic", "sections2"])
def test_mass_matrix_is_symmetric_positive_definite(basis):
    S = _free(basis)
    rng = np.random.default_rng(10)
    for _ in range(5):
        M = S.mass_matrix(_state(S, rng))
        assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
        assert np.linalg.eigvalsh(M).min() > 0.0
        np.linalg.cholesky(M)


@pytest.mark.parametrize("basis", ["constant", "quadratic"])
def test_mdot_minus_2c_is_skew_and_c_nu_is_the_bias(basis):
    S = _free(basis)
    rng = np.random.default_rng(11)
    h = 1e-6
    for _ in range(4):
        s = _state(S, rng)
        C = S.coriolis_matrix(s)
        Mp = S.mass_matrix(S.state_from(s, q=s.q + h * s.q_dot))
        Mm = S.mass_matrix(S.state_from(s, q=s.q - h * s.q_dot))
        N = (Mp - Mm) / (2 * h) - 2 * C
        print(f"\n[model skew] |N + N^T| / |C| = {np.abs(N + N.T).max() / np.abs(C).max():.1e}")
        assert np.abs(N + N.T).max() < SKEW_TOL * np.abs(C).max()
        t = S.terms(s)  # no gravity, no inputs: F = -C nu - K q
        F_ref = -C @ s.nu
        F_ref[6:] -= S.K @ s.q
        assert np.abs(t.F - F_ref).max() < 1e-9 * np.abs(F_ref).max()


def test_energy_is_conserved_without_damping_gravity_inputs():
    """Integrate the model's ODE (free UAV + arm, bending and torsion) with DOP853 for 2 s."""
    S = _free("linear", strains=("bend_y", "bend_z"))
    rng = np.random.default_rng(12)
    s0 = _state(S, rng, qs=3.0)
    n = S.n_q

    def unpack(y):
        return S.state_from(s0, p_w_uav=y[:3], quat_w_uav=y[3:7] / np.linalg.norm(y[3:7]),
                            eta_uav=y[7:13], q=y[13:13 + n], q_dot=y[13 + n:])

    def rhs(_t, y):
        s = unpack(y)
        t = S.terms(s)
        a = np.linalg.solve(t.M, t.F)
        R = Rotation.from_quat(y[3:7] / np.linalg.norm(y[3:7])).as_matrix()
        w = y[7:10]
        x, yq, z, ww = y[3:7]
        dq = 0.5 * np.array([ww * w[0] + yq * w[2] - z * w[1], ww * w[1] + z * w[0] - x * w[2],
                             ww * w[2] + x * w[1] - yq * w[0], -x * w[0] - yq * w[1] - z * w[2]])
        return np.concatenate([R @ y[10:13], dq, a[:6], y[13 + n:], a[6:]])

    y0 = np.concatenate([s0.p_w_uav, s0.quat_w_uav, s0.eta_uav, s0.q, s0.q_dot])
    sol = solve_ivp(rhs, (0.0, 2.0), y0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0, 2.0, 9))
    assert sol.success
    E = [S.energy(unpack(y))["total"] for y in sol.y.T]
    drift = max(abs(e - E[0]) for e in E) / abs(E[0])
    print(f"\n[model energy] relative drift over 2 s = {drift:.2e}")
    assert drift < ENERGY_DRIFT_MAX, drift


def test_kelvin_voigt_damping_dissipates_energy():
    S = _free("constant", damping=1e9)
    s = _state(S, np.random.default_rng(13), qs=1.0)
    E0 = S.energy(s)["total"]
    u = Inputs()
    for _ in range(200):
        s = S.step(s, u)
    assert S.energy(s)["total"] < E0


_NUMPY_PATH = r"""
import json, sys
import numpy as np
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem, Inputs
p = SimParams.preset("seed").with_basis("linear").updated(wall={"c_e": 5.0, "mu": 0.3})
S = CoupledSystem(p)
s = S.initial_state(p_w_uav=(0.0, -0.55, 1.0), q=np.linspace(-1, 1, S.n_q) * 0.5)
s = S.state_from(s, q_dot=np.linspace(1, -1, S.n_q), eta_uav=np.linspace(-0.3, 0.3, 6))
u = Inputs(v_w_cmd=np.array([0.1, 0.2, 0.0]), yaw_rate_cmd=0.1,
           arm_values=np.array([0.3, 0.0, 0.1, 0.0]))
t = S.terms(s, u)
for _ in range(3):
    s = S.step(s, u)
print(json.dumps({"M": t.M.tolist(), "F": t.F.tolist(), "p": t.p,
                  "q": s.q.tolist(), "x": s.p_w_uav.tolist(), "e": s.eta_uav.tolist()}))
"""


def test_pure_numpy_path_matches_compiled_path():
    """The kernels run interpreted (NUMBA_DISABLE_JIT=1) and compiled give the same numbers."""
    out = {}
    for jit in ("0", "1"):
        env = {**os.environ, "NUMBA_DISABLE_JIT": jit}
        r = subprocess.run([sys.executable, "-c", _NUMPY_PATH], env=env, capture_output=True,
                           text=True, timeout=240, check=True)
        out[jit] = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["0"]["p"] > 0  # the case is in contact
    for k in ("M", "F", "q", "x", "e"):
        a, b = np.asarray(out["0"][k]), np.asarray(out["1"][k])
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max()), k
