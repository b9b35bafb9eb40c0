"""Lens distortion on normalised coordinates: OpenCV's plumb_bob and fisheye (equidistant) models.

``model`` "plumb_bob", coefficients ``(k1, k2, p1, p2, k3)`` (ROS "plumb_bob"; OpenCV calib3d,
"Camera Calibration and 3D Reconstruction")::

    r2 = x^2 + y^2,  radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

``model`` "fisheye", coefficients ``(k1, k2, k3, k4)`` (OpenCV ``cv::fisheye``, "Fisheye
camera model"; Kannala & Brandt 2006, eq. 6; ROS "equidistant")::

    r = sqrt(x^2 + y^2),  theta = atan(r)
    theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
    (x_d, y_d) = (theta_d / r) (x, y)

Both map undistorted ``(x, y) = (X/Z, Y/Z)`` to the distorted normalised coordinates that ``K``
takes to pixels. The inverses run Newton's method to convergence (2-D for plumb_bob, on theta
for fisheye) and raise :class:`NumericalError` where the model folds over or (fisheye) the ray
is at or past 90 deg from the axis, which normalised coordinates cannot hold.
``tests/render/test_camera.py`` checks both against ``cv2.projectPoints`` /
``cv2.undistortPoints`` and ``cv2.fisheye.projectPoints`` / ``cv2.fisheye.undistortPoints``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError, NumericalError

Array = NDArray[np.float64]

MODELS = {"plumb_bob": 5, "fisheye": 4}
"""Distortion models and their coefficient counts."""
UNDISTORT_TOL = 1e-13
"""Normalised units: residual of the distortion inverse below which Newton stops (~6e-11 px)."""
UNDISTORT_MAX_ITER = 30
"""Newton iterations allowed before the inverse declares the distortion non-invertible."""
UNDISTORT_FAIL_TOL = 1e-9
"""Normalised units: residual above which an un-converged inverse raises NumericalError."""
FISHEYE_MAX_THETA = math.pi / 2 - 1e-6
"""rad: the widest ray normalised coordinates (X/Z) can hold."""


def check_model(model: str) -> int:
    """The coefficient count of ``model``; ConfigError for an unknown one."""
    if model not in MODELS:
        raise ConfigError(f"distortion model: expected one of {sorted(MODELS)}, got {model!r}")
    return MODELS[model]


def distort(model: str, coeffs: tuple[float, ...], p: Array) -> Array:
    """Normalised (N, 2) -> distorted normalised (N, 2) under ``model``."""
    x, y = p[:, 0], p[:, 1]
    if model == "fisheye":
        r = np.hypot(x, y)
        th = np.arctan(r)
        th_d = th * _fisheye_poly(coeffs, th * th)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(r > 1e-12, th_d / np.where(r > 1e-12, r, 1.0), 1.0)
        return np.stack([x * s, y * s], axis=1)
    k1, k2, p1, p2, k3 = coeffs
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def _fisheye_poly(k: tuple[float, ...], t2: Array) -> Array:
    return 1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))


def _jacobian(coeffs: tuple[float, ...], x: Array, y: Array) -> tuple[Array, ...]:
    k1, k2, p1, p2, k3 = coeffs
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return a, b, b, d


def undistort(model: str, coeffs: tuple[float, ...], pd: Array, strict: bool = True) -> Array:
    """Distorted normalised (N, 2) -> normalised (N, 2): the inverse of :func:`distort`.

    Points with no inverse raise :class:`NumericalError` (``strict``) or are NaN rows.
    """
    if model == "fisheye":
        return _undistort_fisheye(coeffs, pd, strict)
    p = pd.copy()
    for _ in range(UNDISTORT_MAX_ITER):
        r = distort(model, coeffs, p) - pd
        if float(np.max(np.abs(r), initial=0.0)) < UNDISTORT_TOL:
            break
        a, b, c, d = _jacobian(coeffs, p[:, 0], p[:, 1])
        det = a * d - b * c
        det = np.where(np.abs(det) < 1e-300, 1e-300, det)
        p[:, 0] -= (d * r[:, 0] - b * r[:, 1]) / det
        p[:, 1] -= (-c * r[:, 0] + a * r[:, 1]) / det
    res = np.max(np.abs(distort(model, coeffs, p) - pd), axis=1, initial=0.0)
    # A root on a folded branch (radial factor or Jacobian not positive there) is a
    # mathematical preimage but not the ray the pixel saw.
    a, b, c, d = _jacobian(coeffs, p[:, 0], p[:, 1])
    k1, k2, _, _, k3 = coeffs
    r2 = p[:, 0] ** 2 + p[:, 1] ** 2
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    bad = ~(res < UNDISTORT_FAIL_TOL) | ~(a * d - b * c > 0.0) | ~(radial > 0.0)
    return _bad_rows(p, bad, res, strict)


def _undistort_fisheye(k: tuple[float, ...], pd: Array, strict: bool) -> Array:
    th_d = np.hypot(pd[:, 0], pd[:, 1])
    th = th_d.copy()
    for _ in range(UNDISTORT_MAX_ITER):
        t2 = th * th
        f = th * _fisheye_poly(k, t2) - th_d
        if float(np.max(np.abs(f), initial=0.0)) < UNDISTORT_TOL:
            break
        df = 1.0 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
        th = th - f / np.where(np.abs(df) < 1e-300, 1e-300, df)
    t2 = th * th
    res = np.abs(th * _fisheye_poly(k, t2) - th_d)
    df = 1.0 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
    # past 90 deg a ray has no X/Z; where theta_d(theta) folds the root is not the ray seen
    bad = ~(res < UNDISTORT_FAIL_TOL) | ~(df > 0.0) | ~(np.abs(th) < FISHEYE_MAX_THETA)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(th_d > 1e-12, np.tan(th) / np.where(th_d > 1e-12, th_d, 1.0), 1.0)
    return _bad_rows(pd * s[:, None], bad, res, strict)


def _bad_rows(p: Array, bad: NDArray[np.bool_], res: Array, strict: bool) -> Array:
    if not np.any(bad):
        return p
    if strict:
        raise NumericalError(
            f"undistort: distortion not invertible at {int(bad.sum())} of {len(p)} points "
            f"(worst residual {float(np.nanmax(res)):.3g} normalised units)"
        )
    p[bad] = np.nan
    return p
