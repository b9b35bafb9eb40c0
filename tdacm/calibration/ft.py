"""F/T sensor bias and tool load (mass, centre of mass) from wrenches measured at rest.

Model (a rigid tool of mass ``m`` with centre of mass ``c_ft`` in the sensor frame, at rest,
gravity ``g_w`` in world; Kubus, Kroger & Wahl 2008, "On-line estimation of inertial parameters
using a recursive total least-squares approach", eq. 6 restricted to statics)::

    g_ft  = R_world_ft^T g_w                      (3,) m/s^2 in ``ft``
    f_ft  = b_f + m g_ft                          (N)
    tau_ft = b_tau + c_ft x (m g_ft) = b_tau - [g_ft]x (m c_ft)     (N m)

which is linear in ``x = (b_tau, b_f, m, m c_ft)`` (10 unknowns). Each sample adds 6 rows; the
stacked regression is solved by least squares. The set is degenerate unless the gravity
directions seen by the sensor are at least three distinct ones (two give ``m c_ft`` only up to
a line); a near-degenerate set (orientations a few degrees apart) shows up as a large condition
number of the column-scaled regression, and is refused with :class:`CalibrationError`.

Wrenches are ``[angular; linear]`` = ``(tx, ty, tz, fx, fy, fz)`` in N m and N, in the sensor
frame ``ft`` (the order of ``force/wrench`` and of the sim's ``F_ft``).

>>> import numpy as np
>>> R = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])]
>>> cal = FtCalibration(bias=np.zeros(6), mass_kg=0.2, com_m=np.array([0.0, 0.0, 0.05]))
>>> W = [gravity_wrench(cal, Ri) for Ri in R]
>>> fit = solve_ft(R, W)
>>> round(fit.calibration.mass_kg, 9), [round(float(c), 9) + 0.0 for c in fit.calibration.com_m]
(0.2, [0.0, 0.0, 0.05])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import CalibrationError, ConfigError, ShapeError
from tdacm.se3 import cross, skew

Array = NDArray[np.float64]

G_W = (0.0, 0.0, -9.81)
"""m/s^2 in world: gravity (z up), the value ``SimParams.gravity`` uses."""
MIN_SAMPLES = 3
"""Samples needed at the least: three distinct gravity directions fix ``m c_ft``."""
MAX_CONDITION = 50.0
"""Condition number of the column-scaled regression above which the set is refused. It grows as
1 / (angular spread of the gravity directions): six orientations along +-x, +-y, +-z give 1.0,
twelve random ones about 1.2, tool down plus 30 deg tilts about x and y 11.7, the same at 10 deg
38, orientations within about 5 deg of one another 40-50 and more. There a 2 mN m torque noise
on a 0.35 kg tool already moves the centre of mass by millimetres."""
MIN_MASS_KG = 1e-3
"""kg: a fitted tool lighter than this has no meaningful centre of mass (reported as zero)."""
ROTATION_TOL = 1e-6
"""Largest entry of R^T R - I accepted for a rotation matrix (float32 round trips pass)."""


@dataclass(frozen=True)
class FtCalibration:
    """What the force service subtracts from each sample: ``F_ft - bias - gravity_wrench``.

    ``bias``: (6,) ``[angular; linear]`` (N m, N) in ``ft``: the sensor's reading with no load;
    ``mass_kg``: tool mass (kg) below the sensor; ``com_m``: (3,) its centre of mass in ``ft``
    (m); ``g_w``: (3,) gravity in world (m/s^2).
    """

    bias: Array
    mass_kg: float
    com_m: Array
    g_w: Array = field(default_factory=lambda: np.array(G_W))

    def __post_init__(self) -> None:
        b = np.asarray(self.bias, dtype=np.float64).reshape(-1)
        c = np.asarray(self.com_m, dtype=np.float64).reshape(-1)
        g = np.asarray(self.g_w, dtype=np.float64).reshape(-1)
        if b.shape != (6,):
            raise ShapeError(f"FtCalibration.bias: expected 6 values [tx ty tz fx fy fz], "
                             f"got {b.size}")
        if c.shape != (3,) or g.shape != (3,):
            raise ShapeError(f"FtCalibration: com_m and g_w need 3 values, got {c.size}, "
                             f"{g.size}")
        m = float(self.mass_kg)
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c)) and np.all(np.isfinite(g))
                and np.isfinite(m)):
            raise ConfigError("FtCalibration: values must be finite")
        if m < 0.0:
            raise ConfigError(f"FtCalibration.mass_kg: expected >= 0, got {m}")
        for name, a in (("bias", b), ("com_m", c), ("g_w", g)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "mass_kg", m)


@dataclass(frozen=True)
class FtFit:
    """Result of :func:`solve_ft`.

    ``calibration``; ``residual_N`` / ``residual_Nm``: RMS of the force / torque residuals over
    all samples and axes (N, N m); ``condition``: condition number of the column-scaled
    regression (1); ``n_samples``; ``residuals``: (n, 6) per-sample residuals ``[angular;
    linear]`` (measured - model).
    """

    calibration: FtCalibration
    residual_N: float
    residual_Nm: float
    condition: float
    n_samples: int
    residuals: Array


def _rotations(R_world_ft: ArrayLike) -> Array:
    R = np.asarray(R_world_ft, dtype=np.float64)
    if R.ndim == 2:
        R = R[None]
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ShapeError(f"R_world_ft: expected (n, 3, 3), got {R.shape}")
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(initial=0.0)
    if err > ROTATION_TOL or np.any(np.linalg.det(R) <= 0.0):
        raise ConfigError(f"R_world_ft: not rotation matrices (|R^T R - I| = {err:.2g})")
    return R


def gravity_wrench(cal: FtCalibration, R_world_ft: ArrayLike) -> Array:
    """(6,) ``[angular; linear]`` (N m, N) in ``ft``: the tool's weight as the sensor feels it.

    ``R_world_ft``: (3, 3) orientation of the sensor frame in world. Model of the module
    docstring without the bias.
    """
    R = _rotations(R_world_ft)[0]
    f = cal.mass_kg * (R.T @ cal.g_w)
    return np.concatenate([cross(cal.com_m, f), f])


def compensate(cal: FtCalibration, R_world_ft: ArrayLike, F_ft: ArrayLike) -> Array:
    """(6,) external wrench at the sensor: ``F_ft - bias - gravity_wrench(R_world_ft)``.

    ``F_ft``: (6,) measured ``[angular; linear]`` (N m, N) in ``ft``.
    """
    F = np.asarray(F_ft, dtype=np.float64).reshape(-1)
    if F.shape != (6,):
        raise ShapeError(f"F_ft: expected 6 values [tx ty tz fx fy fz], got {F.size}")
    return F - cal.bias - gravity_wrench(cal, R_world_ft)


def regression(R_world_ft: ArrayLike, g_w: ArrayLike = G_W) -> Array:
    """(6 n, 10) matrix ``A`` with ``A x`` = the stacked model wrenches, ``x = (b_tau, b_f, m,
    m c_ft)``; rows per sample are ``[angular; linear]``."""
    R = _rotations(R_world_ft)
    g_ft = np.einsum("nji,j->ni", R, np.asarray(g_w, dtype=np.float64))
    n = R.shape[0]
    A = np.zeros((n, 6, 10))
    A[:, 0:3, 0:3] = np.eye(3)
    A[:, 3:6, 3:6] = np.eye(3)
    A[:, 3:6, 6] = g_ft
    for i in range(n):
        A[i, 0:3, 7:10] = -skew(g_ft[i])
    return A.reshape(6 * n, 10)


def solve_ft(R_world_ft: ArrayLike, wrenches: ArrayLike, g_w: ArrayLike = G_W) -> FtFit:
    """Bias, tool mass and centre of mass from ``n`` samples at rest (module docstring).

    ``R_world_ft``: (n, 3, 3) sensor orientations in world; ``wrenches``: (n, 6) measured
    ``[angular; linear]`` (N m, N) in ``ft``; ``g_w``: (3,) gravity in world (m/s^2).
    Raises :class:`CalibrationError` for fewer than :data:`MIN_SAMPLES` samples or orientations
    that do not span gravity (condition number above :data:`MAX_CONDITION`).
    """
    R = _rotations(R_world_ft)
    W = np.asarray(wrenches, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != 6:
        raise ShapeError(f"wrenches: expected (n, 6) [tx ty tz fx fy fz], got {W.shape}")
    if W.shape[0] != R.shape[0]:
        raise ShapeError(f"expected one wrench per orientation, got {W.shape[0]} wrenches and "
                         f"{R.shape[0]} orientations")
    if not np.all(np.isfinite(W)):
        raise ConfigError("wrenches: values must be finite")
    n = R.shape[0]
    if n < MIN_SAMPLES:
        raise CalibrationError(f"F/T calibration: expected at least {MIN_SAMPLES} samples in "
                               f"different orientations, got {n}")
    g = np.asarray(g_w, dtype=np.float64).reshape(3)
    A = regression(R, g)
    # column scaling: the condition number then measures the geometry, not the units
    scale = np.linalg.norm(A, axis=0)
    As = A / scale
    s = np.linalg.svd(As, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0.0 else float("inf")
    if not cond <= MAX_CONDITION:
        g_ft = np.einsum("nji,j->ni", R, g) / np.linalg.norm(g)
        spread = float(np.degrees(np.arccos(np.clip(g_ft @ g_ft.mean(0) /
                                                     np.linalg.norm(g_ft.mean(0)), -1, 1)).max()))
        raise CalibrationError(
            f"F/T calibration: the {n} orientations do not span gravity (condition number "
            f"{cond:.3g} > {MAX_CONDITION:g}; the gravity directions in the sensor frame lie "
            f"within {spread:.1f} deg of their mean); tilt the sensor through at least three "
            f"clearly different orientations, e.g. tool down, tool sideways in x and in y")
    y = W.reshape(-1)
    xs, *_ = np.linalg.lstsq(As, y, rcond=None)
    x = xs / scale
    m = float(x[6])
    if m < 0.0:
        raise CalibrationError(f"F/T calibration: fitted tool mass {m:.4g} kg is negative; "
                               f"check the sign of gravity and the orientation convention "
                               f"(R_world_ft maps sensor axes into world)")
    com = x[7:10] / m if m > MIN_MASS_KG else np.zeros(3)
    cal = FtCalibration(bias=x[0:6], mass_kg=m, com_m=com, g_w=g)
    res = (y - A @ x).reshape(n, 6)
    return FtFit(
        calibration=cal,
        residual_N=float(np.sqrt(np.mean(res[:, 3:] ** 2))),
        residual_Nm=float(np.sqrt(np.mean(res[:, :3] ** 2))),
        condition=cond,
        n_samples=n,
        residuals=res,
    )


REST_MIN_S = 0.5
"""s: a pose held at least this long (after trimming) counts as a sample at rest."""
REST_ROT_DEG = 0.5
"""deg: a rest spell ends when the orientation leaves its first pose by more than this."""
REST_TRIM_S = 0.1
"""s: cut from both ends of a rest spell (the arm settling, the operator letting go)."""
REST_FORCE_STD_N = 0.2
"""N: largest standard deviation of a force axis within a spell still taken as at rest."""
REST_MIN_WRENCHES = 10
"""Wrench samples a spell needs to be averaged."""


def _mean_rotation(R: Array) -> Array:
    """Chordal L2 mean of (n, 3, 3) rotations (SVD projection of their sum)."""
    U, _, Vt = np.linalg.svd(R.sum(0))
    return U @ np.diag([1.0, 1.0, float(np.linalg.det(U @ Vt))]) @ Vt


def rest_samples(t_wrench_s: ArrayLike, wrenches: ArrayLike, t_pose_s: ArrayLike,
                 R_world_ft: ArrayLike, min_rest_s: float = REST_MIN_S,
                 max_rot_deg: float = REST_ROT_DEG, max_force_std_N: float = REST_FORCE_STD_N
                 ) -> tuple[Array, Array]:
    """Samples at rest from streams: ``(R (k, 3, 3), W (k, 6))`` for :func:`solve_ft`.

    ``t_wrench_s``: (n,) s, ``wrenches``: (n, 6) ``[angular; linear]`` in ``ft``; ``t_pose_s``:
    (m,) s, ``R_world_ft``: (m, 3, 3), on the same clock. A rest spell is a run of poses within
    ``max_rot_deg`` of its first one lasting ``min_rest_s`` after :data:`REST_TRIM_S` is cut
    from both ends; its sample is the mean rotation and the mean wrench over the trimmed spell.
    Spells whose force varies more than ``max_force_std_N`` (moving, touched) are left out.
    """
    tw = np.asarray(t_wrench_s, dtype=np.float64).reshape(-1)
    W = np.asarray(wrenches, dtype=np.float64)
    tp = np.asarray(t_pose_s, dtype=np.float64).reshape(-1)
    R = _rotations(R_world_ft) if len(tp) else np.zeros((0, 3, 3))
    if W.shape != (len(tw), 6) or R.shape[0] != len(tp):
        raise ShapeError(f"rest_samples: expected (n,) times with (n, 6) wrenches and (m,) "
                         f"times with (m, 3, 3) rotations, got {tw.shape}, {W.shape}, "
                         f"{tp.shape}, {R.shape}")
    order = np.argsort(tp, kind="stable")
    tp, R = tp[order], R[order]
    cos_max = np.cos(np.radians(max_rot_deg))
    out_R, out_W = [], []
    i = 0
    while i < len(tp):
        j = i + 1
        # angle between R_i and R_j from the trace: cos = (tr(R_i^T R_j) - 1) / 2
        while j < len(tp) and (np.einsum("ij,ij", R[i], R[j]) - 1.0) / 2.0 >= cos_max:
            j += 1
        t0, t1 = tp[i] + REST_TRIM_S, tp[j - 1] - REST_TRIM_S
        if t1 - t0 >= min_rest_s:
            sel = (tw >= t0) & (tw <= t1)
            if sel.sum() >= REST_MIN_WRENCHES and W[sel, 3:].std(0).max() <= max_force_std_N:
                out_R.append(_mean_rotation(R[i:j]))
                out_W.append(W[sel].mean(0))
        i = j
    return np.array(out_R).reshape(-1, 3, 3), np.array(out_W).reshape(-1, 6)


def to_dict(cal: FtCalibration) -> dict[str, Any]:
    """The ``ft.yaml`` mapping: ``bias`` (6, [tx ty tz fx fy fz] N m / N, ft), ``mass_kg``,
    ``com_m`` (3, m, ft), ``g_w`` (3, m/s^2, world)."""
    return {
        "bias": [float(v) for v in cal.bias],
        "mass_kg": float(cal.mass_kg),
        "com_m": [float(v) for v in cal.com_m],
        "g_w": [float(v) for v in cal.g_w],
    }


def from_dict(d: Any) -> FtCalibration:
    """Inverse of :func:`to_dict`; ``g_w`` defaults to :data:`G_W`."""
    if not isinstance(d, dict):
        raise ConfigError(f"ft calibration: expected a mapping, got {type(d).__name__}")
    missing = {"bias", "mass_kg", "com_m"} - set(d)
    if missing:
        raise ConfigError(f"ft calibration: missing keys {sorted(missing)} (have {sorted(d)})")
    unknown = set(d) - {"bias", "mass_kg", "com_m", "g_w"}
    if unknown:
        raise ConfigError(f"ft calibration: unknown keys {sorted(unknown)}")
    try:
        return FtCalibration(bias=np.asarray(d["bias"], float), mass_kg=float(d["mass_kg"]),
                             com_m=np.asarray(d["com_m"], float),
                             g_w=np.asarray(d.get("g_w", G_W), float))
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError | ShapeError):
            raise
        raise ConfigError(f"ft calibration: {e}") from None


def to_yaml(cal: FtCalibration) -> str:
    """``ft.yaml`` text (block style, one key per line, comments give units and frames)."""
    d = to_dict(cal)
    return (
        "# F/T bias and tool load (tdacm calibrate ft); wrenches are [angular; linear]\n"
        f"bias: {d['bias']}      # [tx, ty, tz] N m, [fx, fy, fz] N, sensor frame\n"
        f"mass_kg: {d['mass_kg']!r}\n"
        f"com_m: {d['com_m']}      # tool centre of mass, m, sensor frame\n"
        f"g_w: {d['g_w']}      # gravity, m/s^2, world\n"
    )


def from_yaml(text: str) -> FtCalibration:
    """Parse ``ft.yaml`` text written by :func:`to_yaml`."""
    try:
        d = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"ft calibration YAML: {e}") from None
    return from_dict(d)


@dataclass
class CaptureStatus:
    """What :meth:`GuidedCapture.step` reports: ``kept`` samples of ``wanted``; ``held_s`` of
    ``hold_s`` the current pose has been held; ``state``: "moving" (no pose or just moved),
    "holding", "too_close" (held, but its gravity direction is within ``min_angle_deg`` of a
    kept one), "unsteady" (held, force varying), "kept" (a sample was just kept), "done"."""

    kept: int
    wanted: int
    held_s: float
    hold_s: float
    state: str


class GuidedCapture:
    """Live capture of samples at rest in distinct orientations (``tdacm calibrate ft
    --from-bus``): feed it poses and wrenches, call :meth:`step`; state is explicit.

    A spell starts at each pose more than ``max_rot_deg`` from the spell's first pose; once it
    has lasted ``REST_TRIM_S + hold_s`` and its last ``hold_s`` of wrenches have a force std at
    most ``max_force_std_N``, their mean and the spell's mean rotation become a sample if its
    gravity direction in the sensor frame is at least ``min_angle_deg`` from every kept one (a
    turn about gravity teaches nothing).
    """

    def __init__(self, wanted: int = 6, hold_s: float = 1.0, min_angle_deg: float = 20.0,
                 max_rot_deg: float = REST_ROT_DEG, max_force_std_N: float = REST_FORCE_STD_N,
                 g_w: ArrayLike = G_W) -> None:
        if wanted < MIN_SAMPLES:
            raise ConfigError(f"GuidedCapture: expected at least {MIN_SAMPLES} orientations, "
                              f"got {wanted}")
        self.wanted, self.hold_s, self.min_angle_deg = wanted, hold_s, min_angle_deg
        self.cos_rot = float(np.cos(np.radians(max_rot_deg)))
        self.max_force_std_N = max_force_std_N
        g = np.asarray(g_w, dtype=np.float64)
        self.g_hat = g / np.linalg.norm(g)
        self.R: list[Array] = []
        self.W: list[Array] = []
        self._spell_t0: float | None = None
        self._spell_R: list[Array] = []
        self._spell_w: list[tuple[float, Array]] = []
        self._spell_used = False

    def add_pose(self, t_s: float, R_world_ft: ArrayLike) -> None:
        R = _rotations(R_world_ft)[0]
        if self._spell_t0 is None or (np.einsum("ij,ij", self._spell_R[0], R) - 1.0) / 2.0 \
                < self.cos_rot:
            self._spell_t0, self._spell_R, self._spell_w = t_s, [R], []
            self._spell_used = False
        else:
            self._spell_R.append(R)

    def add_wrench(self, t_s: float, F_ft: ArrayLike) -> None:
        if self._spell_t0 is not None:
            self._spell_w.append((t_s, np.asarray(F_ft, dtype=np.float64).reshape(6)))

    def _g_ft(self, R: Array) -> Array:
        return R.T @ self.g_hat

    def step(self, t_s: float) -> CaptureStatus:
        """Keep the current spell as a sample if it qualifies; report where the capture is."""
        def status(held: float, state: str) -> CaptureStatus:
            return CaptureStatus(len(self.R), self.wanted, held, self.hold_s, state)

        if len(self.R) >= self.wanted:
            return status(0.0, "done")
        if self._spell_t0 is None:
            return status(0.0, "moving")
        held = max(0.0, t_s - self._spell_t0 - REST_TRIM_S)
        if self._spell_used:
            return status(held, "kept")
        R_mean = _mean_rotation(np.stack(self._spell_R))
        g = self._g_ft(R_mean)
        if any(np.degrees(np.arccos(np.clip(g @ self._g_ft(Rk), -1.0, 1.0)))
               < self.min_angle_deg for Rk in self.R):
            return status(held, "too_close")
        if held < self.hold_s:
            return status(held, "holding")
        # the last hold_s of the spell: a bump early in a hold, or wrenches that lag the poses
        # (a loaded bus), spoil only the window they are in, not the whole hold
        t0 = max(self._spell_t0 + REST_TRIM_S, t_s - self.hold_s)
        self._spell_w = [(t, w) for t, w in self._spell_w if t >= t0]
        Ws = np.array([w for _, w in self._spell_w]).reshape(-1, 6)
        if len(Ws) < REST_MIN_WRENCHES:
            return status(held, "holding")
        if Ws[:, 3:].std(0).max() > self.max_force_std_N:
            return status(held, "unsteady")
        self.R.append(R_mean)
        self.W.append(Ws.mean(0))
        self._spell_used = True
        return status(held, "done" if len(self.R) >= self.wanted else "kept")

    def samples(self) -> tuple[Array, Array]:
        """``(R (k, 3, 3), W (k, 6))`` kept so far, for :func:`solve_ft`."""
        return np.array(self.R).reshape(-1, 3, 3), np.array(self.W).reshape(-1, 6)
