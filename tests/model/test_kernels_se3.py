"""The model's compiled Lie-group kernels (tdacm/model/_lie_kernels.py) re-implement helpers of
tdacm/se3.py (and quaternion helpers) for numba; each is compared here with its reference on
random inputs, compiled and interpreted (NUMBA_DISABLE_JIT=1, in a subprocess: the flag is read
when numba loads)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

# relative to max(1, |reference|): tens of ulps of the largest entry (measured: <= 1.3e-15);
# the kernels evaluate the same closed forms and series in another order (and numba may fuse
# multiply-adds)
TOL = 1e-14


def _twists(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Random twists [w; v] with |w| spread over the series branch (below
    se3.SERIES_THRESHOLD / DSERIES_THRESHOLD), the closed forms and up to past pi."""
    from tdacm import se3

    out = []
    angles = [0.0, 1e-9, 1e-4, 0.3 * se3.SERIES_THRESHOLD, 0.99 * se3.SERIES_THRESHOLD,
              1.01 * se3.SERIES_THRESHOLD, 0.99 * se3.DSERIES_THRESHOLD,
              1.01 * se3.DSERIES_THRESHOLD, 2.0, 3.0, 3.5]
    for k in range(n):
        t = angles[k] if k < len(angles) else float(rng.uniform(0.0, 3.5))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out.append(np.concatenate([t * axis, rng.normal(scale=0.5, size=3)]))
    return out


def _pose(rng: np.random.Generator) -> np.ndarray:
    from tdacm import se3

    return se3.exp_se3(np.concatenate([rng.uniform(-np.pi, np.pi, 3) * 0.6,
                                       rng.normal(size=3)]))


def _quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _err(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max())))


def kernel_errors(seed: int = 7, n: int = 40) -> dict[str, float]:
    """Largest relative error of each kernel against its reference over ``n`` random inputs."""
    from tdacm import quat, se3
    from tdacm.model import _lie_kernels as kn  # the Lie-group kernels live here

    rng = np.random.default_rng(seed)
    errs: dict[str, float] = {}

    def note(name: str, e: float) -> None:
        errs[name] = max(errs.get(name, 0.0), e)

    xis, xids = _twists(rng, n), _twists(rng, n)
    for xi, xid in zip(xis, xids, strict=True):
        y = rng.normal(size=6)
        note("skew", _err(kn.skew(xi[:3]), se3.skew(xi[:3])))
        note("ad", _err(kn.ad(xi), se3.ad(xi)))
        note("ad_apply", _err(_out(kn.ad_apply, xi, y), se3.ad(xi) @ y))
        note("exp_se3", _err(kn.exp_se3(xi), se3.exp_se3(xi)))
        R, p = kn.exp_se3_Rp(xi)
        g = se3.exp_se3(xi)
        note("exp_se3_Rp", max(_err(R, g[:3, :3]), _err(p, g[:3, 3])))
        Tm, Td = kn.T_and_Tdot(xi, xid)
        note("T_and_Tdot.T", _err(Tm, se3.T(xi)))
        note("T_and_Tdot.Tdot", _err(Td, se3.T_dot(xi, xid)))
        t = float(np.linalg.norm(xi[:3]))
        c = np.array(kn._tcoef(t))
        wd = float(xi[:3] @ xid[:3])
        d = wd * np.array(kn._dtcoef(t))
        sc = np.zeros((8, 6))
        out = np.zeros(6)
        kn.T_apply(c, xi, y, out, sc)
        note("T_apply", _err(out, se3.T(xi) @ y))
        kn.Tdot_apply(c, d, xi, xid, y, out, sc)
        note("Tdot_apply", _err(out, se3.T_dot(xi, xid) @ y))
        mu = rng.normal(size=6)
        note("coad_mul", _err(kn.coad_mul(xi, mu), se3.coad(xi) @ mu))
        note("adbar", _err(-kn.adbar(mu) @ xi, se3.coad(xi) @ mu))
        # quaternion of a rotation vector: the rotation matrix of se3's Rodrigues formula
        note("quat_exp", _err(quat.quat_to_R(kn.quat_exp(xi[:3])), se3.exp_so3(xi[:3])))
    for _ in range(n):
        g = _pose(rng)
        y = rng.normal(size=6)
        note("Ad_inv", _err(kn.Ad_inv(g), se3.Ad_inv(g)))
        note("Ad_inv=inv(Ad)", _err(kn.Ad_inv(g), np.linalg.inv(se3.Ad(g))))
        note("Adinv_apply", _err(_out(kn.Adinv_apply, np.ascontiguousarray(g[:3, :3]),
                                      np.ascontiguousarray(g[:3, 3]), y), se3.Ad_inv(g) @ y))
        a, b = _quat(rng), _quat(rng)
        note("quat_to_R", _err(kn.quat_to_R(a), quat.quat_to_R(a)))
        note("quat_mul", _err(quat.quat_to_R(kn.quat_mul(a, b)),
                              quat.quat_to_R(a) @ quat.quat_to_R(b)))
        pos = rng.normal(size=3)
        ref = np.eye(4)
        ref[:3, :3], ref[:3, 3] = quat.quat_to_R(a), pos
        note("pose_matrix", _err(kn.pose_matrix(pos, a), ref))
    return errs


def _out(fn, *args: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    out = np.zeros(6)
    fn(*args, out)
    return out


KERNELS = ("skew", "ad", "ad_apply", "exp_se3", "exp_se3_Rp", "T_and_Tdot.T", "T_and_Tdot.Tdot",
           "T_apply", "Tdot_apply", "coad_mul", "adbar", "quat_exp", "Ad_inv", "Ad_inv=inv(Ad)",
           "Adinv_apply", "quat_to_R", "quat_mul", "pose_matrix")


def _check(errs: dict[str, float]) -> None:
    assert set(errs) == set(KERNELS)
    bad = {k: v for k, v in errs.items() if not v <= TOL}
    assert not bad, bad


def test_kernels_match_se3_compiled() -> None:
    _check(kernel_errors())


def test_kernels_match_se3_interpreted() -> None:
    """The same comparison with the kernels run as plain numpy (NUMBA_DISABLE_JIT=1)."""
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": str(root)}
    r = subprocess.run([sys.executable, str(Path(__file__).resolve())], env=env, cwd=root,
                       capture_output=True, text=True, timeout=240, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["jit_disabled"] is True
    _check(out["errors"])


if __name__ == "__main__":
    from numba import config

    print(json.dumps({"jit_disabled": bool(config.DISABLE_JIT), "errors": kernel_errors()}))
