"""Pinhole camera with OpenCV plumb_bob or fisheye distortion, and its calibration formats.

Conventions (binding; DESIGN.md):

* Camera frame is optical: z forward, x right, y down. Pixel ``(u, v)`` has its origin at the
  **centre** of the top-left pixel (OpenCV's convention), u to the right, v down.
* **Normalised** coordinates are the undistorted ``(x, y) = (X/Z, Y/Z)`` of a point in the
  camera frame; lines ``x sin(theta) + y cos(theta) = rho`` live there (``tdacm.lines``).
* **Distortion** is OpenCV's 5-parameter model ``(k1, k2, p1, p2, k3)`` (ROS "plumb_bob") or,
  with ``model="fisheye"``, OpenCV's fisheye (equidistant) model ``(k1, k2, k3, k4)``, applied
  to normalised coordinates before ``K`` (``u = fx x_d + cx, v = fy y_d + cy``, zero skew);
  the formulas are in :mod:`tdacm.distortion`. Hartley & Zisserman (2004) sec. 6.1 for the
  pinhole.

``project_points`` matches ``cv2.projectPoints`` (``cv2.fisheye.projectPoints``) and ``normalize``
matches ``cv2.undistortPoints`` (``cv2.fisheye.undistortPoints``) run to convergence (tests in
``tests/render/test_camera.py`` use OpenCV as the reference).

Calibration round trips are pure (dict / str in, dict / str out, no files): OpenCV's
``FileStorage`` YAML (``%YAML:1.0`` with ``!!opencv-matrix``) and JSON layout as written by its
calibration sample (``image_width``, ``image_height``, ``camera_matrix``,
``distortion_coefficients``), ROS ``camera_info`` YAML (``camera_matrix: {rows, cols, data}``),
and the fields of ``foxglove.CameraCalibration`` (``width, height, distortion_model, D, K, R, P``).

>>> cam = CameraIntrinsics()
>>> (cam.width, cam.height, round(cam.fx, 3))
(640, 480, 554.256)
>>> import numpy as np
>>> uv = denormalize(cam, np.array([[0.0, 0.0]]))
>>> uv.tolist()
[[319.5, 239.5]]
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from tdacm import distortion as dm
from tdacm.errors import ConfigError, ShapeError
from tdacm.se3 import check_transform

Array = NDArray[np.float64]

DEFAULT_HFOV_RAD = math.radians(60.0)
"""Horizontal field of view of the default 640x480 camera (close to a Logitech C615 at 4:3)."""

_DEFAULT_F = 320.0 / math.tan(DEFAULT_HFOV_RAD / 2.0)


def _dist_tuple(d: Any, model: str = "plumb_bob") -> tuple[float, ...]:
    n = dm.check_model(model)
    a = np.asarray(d, dtype=np.float64).reshape(-1)
    if model == "fisheye" and a.size != 4 and not np.any(a):
        a = a[:0]  # the default (plumb_bob's five zeros): no fisheye distortion terms
    if model == "fisheye" and a.size not in (0, 4):
        raise ShapeError(f"distortion: expected 4 fisheye coefficients (k1 k2 k3 k4), got {a.size}")
    if a.size not in (4, 5, 8) and a.size != 0:
        raise ShapeError(
            f"distortion: expected 5 OpenCV coefficients (k1 k2 p1 p2 k3), got {a.size}"
        )
    if a.size == 8:
        if np.any(a[5:] != 0.0):
            raise ConfigError("distortion: the rational model (k4..k6 != 0) is not supported")
        a = a[:5]
    out = np.zeros(n)
    out[: a.size] = a
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"distortion: coefficients must be finite, got {out.tolist()}")
    return tuple(float(v) for v in out)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics plus OpenCV distortion; immutable and hashable.

    ``fx, fy``: focal lengths (px); ``cx, cy``: principal point (px, pixel-centre origin);
    ``width, height``: image size (px); ``dist``: ``(k1, k2, p1, p2, k3)`` (1), or with
    ``model`` "fisheye" ``(k1, k2, k3, k4)`` (1, :mod:`tdacm.distortion`).
    Default: 640x480 with a 60 deg horizontal field of view, principal point at the centre.
    """

    fx: float = _DEFAULT_F
    fy: float = _DEFAULT_F
    cx: float = 319.5
    cy: float = 239.5
    width: int = 640
    height: int = 480
    dist: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    model: str = "plumb_bob"

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ConfigError(f"CameraIntrinsics.{name}: expected a finite number, got {v}")
            object.__setattr__(self, name, v)
        if self.fx <= 0 or self.fy <= 0:
            raise ConfigError(
                f"CameraIntrinsics: focal lengths must be > 0, got {self.fx}, {self.fy}"
            )
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or int(v) <= 0:
                raise ConfigError(f"CameraIntrinsics.{name}: expected a positive integer, got {v}")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "dist", _dist_tuple(self.dist, self.model))

    @property
    def K(self) -> Array:
        """(3, 3) camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (px)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> Array:
        """(5,) distortion ``(k1, k2, p1, p2, k3)``, or (4,) ``(k1..k4)`` for fisheye."""
        return np.array(self.dist)

    @property
    def has_distortion(self) -> bool:
        """Whether pixels differ from the pinhole's (a fisheye always does: theta_d != r)."""
        return self.model == "fisheye" or any(c != 0.0 for c in self.dist)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in px, the order OpenCV's ``dsize`` arguments take."""
        return (self.width, self.height)

    @classmethod
    def from_fov(
        cls, hfov_rad: float, width: int = 640, height: int = 480, dist: ArrayLike = (0, 0, 0, 0, 0)
    ) -> CameraIntrinsics:
        """Square pixels, centred principal point, horizontal field of view ``hfov_rad``."""
        if not 0.0 < hfov_rad < math.pi:
            raise ConfigError(f"from_fov: expected 0 < hfov < pi rad, got {hfov_rad}")
        f = 0.5 * width / math.tan(0.5 * hfov_rad)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height, _dist_tuple(dist))

    @classmethod
    def from_K(
        cls, K: ArrayLike, width: int = 640, height: int = 480, dist: ArrayLike = (0, 0, 0, 0, 0),
        model: str = "plumb_bob",
    ) -> CameraIntrinsics:
        """From a (3, 3) camera matrix; skew must be zero."""
        M = np.asarray(K, dtype=np.float64)
        if M.shape != (3, 3):
            raise ShapeError(f"K: expected (3, 3), got {M.shape}")
        if M[0, 1] != 0.0 or np.any(M[2] != (0.0, 0.0, 1.0)) or M[1, 0] != 0.0:
            raise ConfigError(
                f"K: expected [[fx,0,cx],[0,fy,cy],[0,0,1]] (no skew), got {M.tolist()}"
            )
        return cls(M[0, 0], M[1, 1], M[0, 2], M[1, 2], width, height,
                   _dist_tuple(dist, model), model)


# ------------------------------------------------------------------------- distortion


def _as_points(a: ArrayLike, dim: int, name: str) -> tuple[Array, bool]:
    p = np.asarray(a, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == dim:
        return p[None, :], True
    if p.ndim == 2 and p.shape[1] == dim:
        return p, False
    raise ShapeError(f"{name}: expected ({dim},) or (N, {dim}), got shape {p.shape}")


def distort(cam: CameraIntrinsics, xy: ArrayLike) -> Array:
    """Normalised (N, 2) or (2,) -> distorted normalised coordinates (``cam.model``)."""
    p, one = _as_points(xy, 2, "xy")
    out = dm.distort(cam.model, cam.dist, p)
    return out[0] if one else out


def undistort(cam: CameraIntrinsics, xy_d: ArrayLike, strict: bool = True) -> Array:
    """Distorted normalised (N, 2) -> normalised, by Newton's method on ``distort``.

    Where the distortion cannot be inverted (far outside the calibrated field; for a fisheye, a
    ray at or past 90 deg) raises NumericalError, or with ``strict=False`` gives NaN rows.
    """
    pd, one = _as_points(xy_d, 2, "xy_d")
    if not cam.has_distortion:
        return pd[0].copy() if one else pd.copy()
    p = dm.undistort(cam.model, cam.dist, pd, strict)
    return p[0] if one else p


# ------------------------------------------------------------------- pixels <-> normalised


def normalize(cam: CameraIntrinsics, uv: ArrayLike, strict: bool = True) -> Array:
    """Pixels (N, 2) or (2,) -> undistorted normalised coordinates; ``cv2.undistortPoints``.

    ``strict=False``: a pixel with no ray in front of the camera (past a fisheye's 90 deg, or
    where plumb_bob folds) is a NaN row instead of a NumericalError.
    """
    p, one = _as_points(uv, 2, "uv")
    xd = np.stack([(p[:, 0] - cam.cx) / cam.fx, (p[:, 1] - cam.cy) / cam.fy], axis=1)
    out = undistort(cam, xd, strict)
    return out[0] if one else out


def denormalize(cam: CameraIntrinsics, xy: ArrayLike) -> Array:
    """Normalised (N, 2) or (2,) -> pixels, distortion applied; inverse of :func:`normalize`."""
    p, one = _as_points(xy, 2, "xy")
    d = distort(cam, p) if cam.has_distortion else p
    out = np.stack([cam.fx * d[:, 0] + cam.cx, cam.fy * d[:, 1] + cam.cy], axis=1)
    return out[0] if one else out


# ------------------------------------------------------------------------- projection


def transform_points(T_a_b: ArrayLike, P_b: ArrayLike) -> Array:
    """Points (N, 3) or (3,) in frame b -> frame a, with ``T_a_b`` (4, 4)."""
    T = check_transform(T_a_b, "T_a_b")
    P, one = _as_points(P_b, 3, "P_b")
    out = P @ T[:3, :3].T + T[:3, 3]
    return out[0] if one else out


def project_normalized(T_cam_w: ArrayLike, P_w: ArrayLike) -> tuple[Array, Array]:
    """World points (N, 3) -> (normalised (N, 2), depth Z (N,) m in ``camera``).

    Rows with ``Z <= 0`` (at or behind the camera centre) get NaN coordinates: they have no
    image. Pinhole model, Hartley & Zisserman (2004) eq. 6.2.
    """
    P, _ = _as_points(P_w, 3, "P_w")
    Pc = transform_points(T_cam_w, P)
    Z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = Pc[:, :2] / Z[:, None]
    xy[Z <= 0.0] = np.nan
    return xy, Z


def project_points(cam: CameraIntrinsics, T_cam_w: ArrayLike, P_w: ArrayLike) -> Array:
    """World points (N, 3) or (3,) -> pixels (N, 2) or (2,), distortion applied.

    ``T_cam_w``: (4, 4) world -> camera (optical). Matches ``cv2.projectPoints`` with
    ``rvec, tvec`` of ``T_cam_w``. Points at or behind the camera centre give NaN rows (no image;
    NaN cannot be mistaken for a pixel).
    """
    P, one = _as_points(P_w, 3, "P_w")
    xy, _ = project_normalized(T_cam_w, P)
    uv = denormalize(cam, xy)
    return uv[0] if one else uv


def clip_segment_to_depth(
    P1_c: ArrayLike, P2_c: ArrayLike, z_min: float
) -> tuple[Array, Array] | None:
    """Clip a segment (camera frame, m) to the half space ``Z >= z_min``; None if fully behind."""
    a = np.asarray(P1_c, dtype=np.float64)
    b = np.asarray(P2_c, dtype=np.float64)
    za, zb = a[2] - z_min, b[2] - z_min
    if za < 0 and zb < 0:
        return None
    if za >= 0 and zb >= 0:
        return a, b
    t = za / (za - zb)
    c = a + t * (b - a)
    return (a, c) if za >= 0 else (c, b)


def project_segment(
    cam: CameraIntrinsics,
    T_cam_w: ArrayLike,
    P1_w: ArrayLike,
    P2_w: ArrayLike,
    z_min: float = 1e-3,
) -> Array | None:
    """3D segment (world, m) -> pixel endpoints (2, 2), clipped to depth ``z_min`` (m).

    Returns None when the whole segment lies behind ``z_min`` (it has no image at all). With
    distortion the image of a straight segment is curved; its endpoints are exact.
    """
    T = check_transform(T_cam_w, "T_cam_w")
    a, b = transform_points(T, np.stack([np.asarray(P1_w, float), np.asarray(P2_w, float)]))
    clipped = clip_segment_to_depth(a, b, z_min)
    if clipped is None:
        return None
    ends = np.stack(clipped)
    return denormalize(cam, ends[:, :2] / ends[:, 2:3])


# -------------------------------------------------------------------- calibration I/O


def to_dict(cam: CameraIntrinsics, camera_name: str = "camera") -> dict[str, Any]:
    """OpenCV calibration layout as a plain dict (``cv2.FileStorage`` JSON structure).

    Keys: ``image_width``, ``image_height``, ``camera_name``, ``camera_matrix`` and
    ``distortion_coefficients`` (``{"type_id": "opencv-matrix", rows, cols, dt, data}``),
    ``distortion_model`` ("plumb_bob", or "fisheye" with 4 coefficients).
    """
    return {
        "image_width": cam.width,
        "image_height": cam.height,
        "camera_name": camera_name,
        "camera_matrix": {
            "type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d",
            "data": [float(v) for v in cam.K.reshape(-1)],
        },
        "distortion_model": cam.model,
        "distortion_coefficients": {
            "type_id": "opencv-matrix", "rows": 1, "cols": len(cam.dist), "dt": "d",
            "data": [float(v) for v in cam.dist],
        },
    }


def _matrix(d: Any, name: str, shape: tuple[int, ...] | None = None) -> Array:
    if isinstance(d, dict):
        if "data" not in d:
            raise ConfigError(f"{name}: expected a matrix with 'rows', 'cols', 'data', got {d!r}")
        data = np.asarray(d["data"], dtype=np.float64)
        rows, cols = d.get("rows"), d.get("cols")
        if rows is not None and cols is not None:
            if data.size != int(rows) * int(cols):
                raise ConfigError(f"{name}: {rows}x{cols} matrix with {data.size} values")
            data = data.reshape(int(rows), int(cols))
    else:
        data = np.asarray(d, dtype=np.float64)
    if shape is not None:
        if data.size != int(np.prod(shape)):
            raise ConfigError(f"{name}: expected {int(np.prod(shape))} values, got {data.size}")
        data = data.reshape(shape)
    return data


def from_dict(d: dict[str, Any]) -> CameraIntrinsics:
    """Inverse of :func:`to_dict`; also reads ROS ``camera_info`` YAML dicts.

    Accepts ``image_width``/``image_height`` (OpenCV, ROS) or ``width``/``height``;
    ``camera_matrix`` or ``K``; ``distortion_coefficients`` or ``D``. Missing distortion is zero.
    ``distortion_model`` "fisheye" (or ROS's "equidistant") is the fisheye model.
    """
    if not isinstance(d, dict):
        raise ConfigError(f"calibration: expected a mapping, got {type(d).__name__}")
    try:
        width = d["image_width"] if "image_width" in d else d["width"]
        height = d["image_height"] if "image_height" in d else d["height"]
        Kd = d["camera_matrix"] if "camera_matrix" in d else d["K"]
    except KeyError as e:
        raise ConfigError(f"calibration: missing key {e.args[0]!r} (have {sorted(d)})") from None
    model = _MODEL_NAMES.get(d.get("distortion_model", "plumb_bob"))
    if model is None:
        raise ConfigError(f"calibration: distortion_model must be one of {sorted(_MODEL_NAMES)},"
                          f" got {d.get('distortion_model')!r}")
    Dd = d.get("distortion_coefficients", d.get("D", [0.0] * dm.MODELS[model]))
    K = _matrix(Kd, "camera_matrix", (3, 3))
    D = _matrix(Dd, "distortion_coefficients").reshape(-1)
    return CameraIntrinsics.from_K(K, int(width), int(height), D, model)


_MODEL_NAMES = {"plumb_bob": "plumb_bob", "rational_polynomial": "plumb_bob",
                "fisheye": "fisheye", "equidistant": "fisheye"}
"""distortion_model names read (OpenCV's, ROS's) -> ours."""


class _OpenCVLoader(yaml.SafeLoader):
    """SafeLoader that understands OpenCV's ``!!opencv-matrix`` tag."""


def _opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    if not isinstance(node, yaml.MappingNode):
        raise ConfigError(
            f"!!opencv-matrix: expected a mapping (rows, cols, dt, data), got {node.id}"
        )
    return dict(loader.construct_mapping(node, deep=True))


_OpenCVLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def to_opencv_yaml(cam: CameraIntrinsics, camera_name: str = "camera") -> str:
    """``cv2.FileStorage``-readable YAML text (``%YAML:1.0``, ``!!opencv-matrix``)."""
    d = to_dict(cam, camera_name)

    def mat(m: dict[str, Any]) -> str:
        data = ", ".join(repr(float(v)) for v in m["data"])
        return (
            f"!!opencv-matrix\n   rows: {m['rows']}\n   cols: {m['cols']}\n   dt: d\n"
            f"   data: [ {data} ]"
        )

    return (
        "%YAML:1.0\n---\n"
        f"image_width: {d['image_width']}\n"
        f"image_height: {d['image_height']}\n"
        f"camera_name: {json.dumps(camera_name)}\n"
        f"camera_matrix: {mat(d['camera_matrix'])}\n"
        f"distortion_model: {d['distortion_model']}\n"
        f"distortion_coefficients: {mat(d['distortion_coefficients'])}\n"
    )


def from_yaml(text: str) -> CameraIntrinsics:
    """Parse OpenCV ``FileStorage`` YAML (``%YAML:1.0``) or ROS ``camera_info`` YAML text."""
    lines = text.splitlines()
    if lines and lines[0].startswith("%YAML:"):
        # OpenCV writes "%YAML:1.0", which is not a valid YAML 1.1 directive.
        lines = lines[1:]
    try:
        d = yaml.load("\n".join(lines), Loader=_OpenCVLoader)  # a SafeLoader subclass
    except yaml.YAMLError as e:
        raise ConfigError(f"calibration YAML: {e}") from None
    return from_dict(d)


def to_json(cam: CameraIntrinsics, camera_name: str = "camera") -> str:
    """JSON text in ``cv2.FileStorage``'s JSON layout (readable with ``FILE_STORAGE_MEMORY``)."""
    return json.dumps(to_dict(cam, camera_name), indent=2)


def from_json(text: str) -> CameraIntrinsics:
    """Parse the JSON of :func:`to_json` or of ``cv2.FileStorage`` (JSON format)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"calibration JSON: {e}") from None
    return from_dict(d)


def to_camera_info(cam: CameraIntrinsics) -> dict[str, Any]:
    """Fields of ``foxglove.CameraCalibration`` / ROS ``sensor_msgs/CameraInfo``.

    ``width, height`` (px), ``distortion_model`` "plumb_bob" (``D`` 5) or ROS's "equidistant"
    for a fisheye (``D`` 4), ``K`` (9, row-major),
    ``R`` (9, identity: monocular, unrectified) and ``P`` (12) = ``[K | 0]``.
    """
    K = cam.K
    P = np.hstack([K, np.zeros((3, 1))])
    return {
        "width": cam.width,
        "height": cam.height,
        "distortion_model": "equidistant" if cam.model == "fisheye" else "plumb_bob",
        "D": [float(v) for v in cam.dist],
        "K": [float(v) for v in K.reshape(-1)],
        "R": [float(v) for v in np.eye(3).reshape(-1)],
        "P": [float(v) for v in P.reshape(-1)],
    }


def from_camera_info(d: Any) -> CameraIntrinsics:
    """From ``to_camera_info`` fields, given as a dict or an object with those attributes
    (e.g. a decoded ``foxglove.CameraCalibration``)."""
    get = d.get if isinstance(d, dict) else (lambda k, default=None: getattr(d, k, default))
    name = get("distortion_model", "plumb_bob") or "plumb_bob"
    model = _MODEL_NAMES.get(name)
    if model is None:
        raise ConfigError(f"camera_info: distortion_model must be one of {sorted(_MODEL_NAMES)},"
                          f" got {name!r}")
    K = list(get("K", []) or [])
    if len(K) != 9:
        raise ConfigError(f"camera_info: expected 9 values in K, got {len(K)}")
    D = list(get("D", []) or [])
    w, h = get("width"), get("height")
    if not w or not h:
        raise ConfigError(f"camera_info: expected positive width and height, got {w} x {h}")
    return CameraIntrinsics.from_K(np.reshape(K, (3, 3)), int(w), int(h), D, model)
