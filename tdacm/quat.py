"""Unit quaternions, scalar-last (x, y, z, w) as on the wire and in scipy. Hamilton product.

Pure numpy and outside :mod:`tdacm.model`, so that the controller and the device codecs use it
without loading the model's compiled kernels.

>>> import numpy as np
>>> bool(np.allclose(quat_to_R(R_to_quat(np.eye(3))), np.eye(3)))
True
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def quat_to_R(q: Array) -> Array:
    """(4,) unit quaternion (x, y, z, w) -> (3, 3) rotation."""
    # a float64 vector as Python floats: the same IEEE double arithmetic as on numpy
    # scalars, 3x cheaper (other dtypes keep their own arithmetic)
    fast = isinstance(q, np.ndarray) and q.dtype == np.float64 and q.ndim == 1
    x, y, z, w = q.tolist() if fast else q
    return _R(x, y, z, w)


def _R(x: float, y: float, z: float, w: float) -> Array:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def unit_quat_to_R(q: ArrayLike) -> Array:
    """(4,) quaternion (x, y, z, w) of any non-zero length -> (3, 3) rotation: normalised first,
    for quaternions off the wire or out of an integrator."""
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):  # np.linalg.norm's arithmetic (sqrt of q . q), the division on floats
        n = math.sqrt(float(q.dot(q)))
        if n > 0.0 and math.isfinite(n):  # else numpy's nan/inf, with its warning
            x, y, z, w = q.tolist()
            return _R(x / n, y / n, z / n, w / n)
    return quat_to_R(q / np.linalg.norm(q))


def R_to_quat(R: Array) -> Array:
    """(3, 3) rotation -> (4,) unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s,
                      s / 4])
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s,
                      (R[2, 1] - R[1, 2]) / s])
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s,
                      (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4,
                      (R[1, 0] - R[0, 1]) / s])
    q = q / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def yaw_quat(yaw: float) -> Array:
    """Rotation about world z by yaw (rad) as (x, y, z, w)."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def rpy_to_R(roll: float, pitch: float, yaw: float) -> Array:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (fixed-axis XYZ), rad."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def R_to_rpy(R: Array) -> Array:
    """Inverse of rpy_to_R: (3,) [roll, pitch, yaw] rad."""
    return np.array([np.arctan2(R[2, 1], R[2, 2]), np.arcsin(np.clip(-R[2, 0], -1, 1)),
                     np.arctan2(R[1, 0], R[0, 0])])
