"""Camera intrinsics from views of a planar board: ChArUco or checkerboard, OpenCV's solver.

Detection: ChArUco corners by ``cv2.aruco.CharucoDetector.detectBoard`` (markers, then the
chessboard corners between them, refined to sub-pixel); checkerboard inner corners by
``cv2.findChessboardCorners`` and ``cv2.cornerSubPix``. Solve: ``cv2.calibrateCamera``
(Zhang 2000, "A flexible new technique for camera calibration"; OpenCV calib3d) for the
5-parameter plumb_bob distortion, ``cv2.fisheye.calibrate`` (Kannala & Brandt 2006) for the
fisheye model; both are models :class:`tdacm.camera.CameraIntrinsics` holds.

Board frame (OpenCV's): origin at the board's top-left outer corner, x along the first row of
squares, y down the columns, z into the board; points in m. ``squares = (cols, rows)`` counts
*squares* for both board kinds (a 9x6-square checkerboard has 8x5 inner corners).

Images are uint8 grey ``(H, W)`` or BGR ``(H, W, 3)``. Nothing here reads files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.camera import CameraIntrinsics, project_points
from tdacm.distortion import MODELS, check_model
from tdacm.errors import CalibrationError, ConfigError, ShapeError

Array = NDArray[np.float64]

MIN_VIEWS = 4
"""Views with a board needed at the least: each gives 2 constraints on the 5 pinhole terms plus
distortion; four well-spread views are OpenCV's documented practical minimum."""
MIN_CORNERS = 6
"""Corners a view needs to count (a homography needs 4 in general position; 6 leaves slack)."""
SUBPIX_WINDOW = (5, 5)
"""px: half-size of the cornerSubPix search window for checkerboard corners."""
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
"""cornerSubPix stops after 50 iterations or a 1e-4 px step."""

BoardKind = Literal["charuco", "checker"]


@dataclass(frozen=True)
class BoardSpec:
    """A planar calibration board.

    ``kind``: "charuco" or "checker"; ``squares``: (cols, rows) count of squares;
    ``square_m``: side of a square (m); ``marker_m``: side of an ArUco marker (m, ChArUco
    only); ``dictionary``: name of the predefined ArUco dictionary (``cv2.aruco.DICT_*``);
    ``legacy``: the pre-4.6 ChArUco layout (boards with an even row count printed by old
    OpenCV or by calib.io).
    """

    kind: BoardKind = "charuco"
    squares: tuple[int, int] = (7, 5)
    square_m: float = 0.03
    marker_m: float = 0.022
    dictionary: str = "DICT_5X5_100"
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("charuco", "checker"):
            raise ConfigError(f"board: expected kind charuco or checker, got {self.kind!r}")
        c, r = (int(v) for v in self.squares)
        if c < 3 or r < 3:
            raise ConfigError(f"board: expected at least 3x3 squares, got {c}x{r}")
        object.__setattr__(self, "squares", (c, r))
        if not self.square_m > 0.0:
            raise ConfigError(f"board: square side must be > 0 m, got {self.square_m}")
        if self.kind == "charuco":
            if not 0.0 < self.marker_m < self.square_m:
                raise ConfigError(f"board: expected 0 < marker side < square side "
                                  f"({self.square_m} m), got {self.marker_m} m")
            if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
                raise ConfigError(f"board: unknown ArUco dictionary {self.dictionary!r} "
                                  f"(e.g. DICT_5X5_100, DICT_4X4_50, DICT_APRILTAG_36h11)")

    @property
    def inner_corners(self) -> tuple[int, int]:
        """(cols, rows) of inner chessboard corners, OpenCV's ``patternSize``."""
        return (self.squares[0] - 1, self.squares[1] - 1)

    @property
    def n_corners(self) -> int:
        c, r = self.inner_corners
        return c * r


def charuco_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    """The OpenCV ``CharucoBoard`` of ``spec`` (kind "charuco")."""
    if spec.kind != "charuco":
        raise ConfigError(f"charuco_board: expected a charuco spec, got {spec.kind!r}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    board = cv2.aruco.CharucoBoard(spec.squares, spec.square_m, spec.marker_m, d)
    board.setLegacyPattern(spec.legacy)
    return board


def board_image(spec: BoardSpec, px_per_square: int, margin_px: int = 0) -> NDArray[np.uint8]:
    """uint8 grey image of the board, ``px_per_square`` px a square, for printing or rendering."""
    c, r = spec.squares
    size = (c * px_per_square + 2 * margin_px, r * px_per_square + 2 * margin_px)
    if spec.kind == "charuco":
        return np.asarray(charuco_board(spec).generateImage(size, marginSize=margin_px,
                                                            borderBits=1), np.uint8)
    img = np.full((size[1], size[0]), 255, np.uint8)
    for j in range(r):
        for i in range(c):
            if (i + j) % 2 == 0:
                y0, x0 = margin_px + j * px_per_square, margin_px + i * px_per_square
                img[y0:y0 + px_per_square, x0:x0 + px_per_square] = 0
    return img


def board_corners_m(spec: BoardSpec) -> Array:
    """(n_corners, 3) inner corners in the board frame (m), in OpenCV's corner-id order."""
    if spec.kind == "charuco":
        return np.asarray(charuco_board(spec).getChessboardCorners(), np.float64).reshape(-1, 3)
    c, r = spec.inner_corners
    ii, jj = np.meshgrid(np.arange(1, c + 1), np.arange(1, r + 1))
    return np.column_stack([ii.ravel() * spec.square_m, jj.ravel() * spec.square_m,
                            np.zeros(c * r)])


@dataclass(frozen=True)
class BoardView:
    """Corners found in one image: ``ids`` (n,) corner ids (index into
    :func:`board_corners_m`), ``P_board`` (n, 3) m in the board frame, ``uv`` (n, 2) px."""

    ids: NDArray[np.int64]
    P_board: Array
    uv: Array


def _grey(image: NDArray) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ShapeError(f"image: expected uint8, got {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 3:
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), np.uint8)
    if img.ndim == 2:
        return img
    raise ShapeError(f"image: expected (H, W) or (H, W, 3), got {img.shape}")


class BoardDetector:
    """Finds a :class:`BoardSpec`'s corners in images; holds OpenCV's detector between calls."""

    def __init__(self, spec: BoardSpec) -> None:
        self.spec = spec
        self.P_board = board_corners_m(spec)
        if spec.kind == "charuco":
            self.board = charuco_board(spec)
            self.detector = cv2.aruco.CharucoDetector(self.board)

    def detect(self, image: NDArray) -> BoardView:
        """Corners in ``image``; raises :class:`CalibrationError` if fewer than
        :data:`MIN_CORNERS` are found, or (ChArUco) they all lie on one line."""
        grey = _grey(image)
        if self.spec.kind == "charuco":
            corners, ids, _, marker_ids = self.detector.detectBoard(grey)
            n_markers = 0 if marker_ids is None else len(marker_ids)
            n = 0 if ids is None else len(ids)
            if n < MIN_CORNERS:
                raise CalibrationError(
                    f"board not found: {n_markers} ArUco markers ({self.spec.dictionary}) and "
                    f"{n} ChArUco corners, expected at least {MIN_CORNERS} corners")
            ids_ = np.asarray(ids, np.int64).reshape(-1)
            if self.board.checkCharucoCornersCollinear(ids):
                raise CalibrationError(f"board: the {n} corners found lie on one line")
            uv = np.asarray(corners, np.float64).reshape(-1, 2)
        else:
            pattern = self.spec.inner_corners
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            ok, corners = cv2.findChessboardCorners(grey, pattern, flags=flags)
            if not ok:
                raise CalibrationError(f"board not found: no {pattern[0]}x{pattern[1]} inner "
                                       f"corners ({self.spec.squares[0]}x"
                                       f"{self.spec.squares[1]} squares)")
            corners = cv2.cornerSubPix(grey, corners, SUBPIX_WINDOW, (-1, -1), SUBPIX_CRITERIA)
            uv = np.asarray(corners, np.float64).reshape(-1, 2)
            ids_ = np.arange(len(uv), dtype=np.int64)
        return BoardView(ids=ids_, P_board=self.P_board[ids_], uv=uv)


@dataclass(frozen=True)
class IntrinsicsFit:
    """Result of :func:`calibrate_intrinsics`.

    ``camera``; ``rms_px``: RMS reprojection error over all corners (px); ``view_rms_px``:
    (n_views,) per view (px); ``std_K``: (4,) standard deviations of ``fx, fy, cx, cy`` (px)
    from OpenCV's covariance; ``T_cam_board``: (n_views, 4, 4) board poses (m);
    ``n_corners``: corners used in all.
    """

    camera: CameraIntrinsics
    rms_px: float
    view_rms_px: Array
    std_K: Array
    T_cam_board: Array
    n_corners: int


def pose_from_rvec(rvec: ArrayLike, tvec: ArrayLike) -> Array:
    """(4, 4) pose from OpenCV's Rodrigues vector and translation (solvePnP, calibrateCamera)."""
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, np.float64).reshape(3)
    return T


def calibrate_intrinsics(views: list[BoardView], width: int, height: int,
                         fix_k3: bool = False, model: str = "plumb_bob") -> IntrinsicsFit:
    """Intrinsics and distortion from board views: ``cv2.calibrateCamera`` (``model``
    "plumb_bob") or ``cv2.fisheye.calibrate`` ("fisheye", :mod:`tdacm.distortion`).

    ``views``: at least :data:`MIN_VIEWS` views with :data:`MIN_CORNERS` corners each;
    ``width, height``: image size (px); ``fix_k3``: hold k3 at 0 (``CALIB_FIX_K3``; few views
    or a mild lens, where a free k3 over-fits the image corners), and for a fisheye k3 and k4.
    Raises :class:`CalibrationError` on too few views or a solve that does not converge to
    finite values. The per-view RMS is recomputed through :func:`tdacm.camera.project_points`
    (the code the services project with); for a fisheye ``std_K`` is NaN (OpenCV's fisheye
    solver gives no covariance).
    """
    check_model(model)
    good = [v for v in views if len(v.ids) >= MIN_CORNERS]
    if len(good) < MIN_VIEWS:
        raise CalibrationError(f"camera calibration: expected at least {MIN_VIEWS} views with "
                               f"the board, got {len(good)}")
    size = (int(width), int(height))
    try:
        if model == "fisheye":
            K, D, rvecs, tvecs = _fisheye_solve(good, size, fix_k3)
            std = np.full(4, np.nan)
        else:
            obj = [v.P_board.astype(np.float32).reshape(-1, 1, 3) for v in good]
            img = [v.uv.astype(np.float32).reshape(-1, 1, 2) for v in good]
            _, K, D, rvecs, tvecs, std_in, _, _ = cv2.calibrateCameraExtended(
                obj, img, size, np.eye(3), np.zeros(5),
                flags=cv2.CALIB_FIX_K3 if fix_k3 else 0)
            std = np.asarray(std_in, np.float64).reshape(-1)[:4]
    except cv2.error as e:
        raise CalibrationError(f"camera calibration: OpenCV could not solve ({e.err})") from None
    D = np.asarray(D, np.float64).reshape(-1)[: MODELS[model]]
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(D))):
        raise CalibrationError("camera calibration: the solve gave non-finite values; the "
                               "views are probably too similar (tilt the board more)")
    cam = CameraIntrinsics.from_K(np.asarray(K, np.float64), *size, D, model)
    T = np.stack([pose_from_rvec(r, t) for r, t in zip(rvecs, tvecs, strict=True)])
    sq = [np.sum((project_points(cam, Ti, v.P_board) - v.uv) ** 2, axis=1)
          for Ti, v in zip(T, good, strict=True)]
    rms = float(np.sqrt(np.mean(np.concatenate(sq))))
    if not np.isfinite(rms):
        raise CalibrationError("camera calibration: the board poses are not finite; the views "
                               "are probably too similar (tilt the board more)")
    return IntrinsicsFit(
        camera=cam,
        rms_px=rms,
        view_rms_px=np.array([np.sqrt(np.mean(s)) for s in sq]),
        std_K=std, T_cam_board=T,
        n_corners=int(sum(len(v.ids) for v in good)),
    )


FISHEYE_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
"""cv2.fisheye.calibrate stops after 200 iterations or a relative step of 1e-12 (its default,
20 and DBL_EPSILON, stops short of the optimum on wide views)."""


def _fisheye_solve(views: list[BoardView], size: tuple[int, int], fix_k3: bool
                   ) -> tuple[Array, Array, list[Array], list[Array]]:
    obj = [v.P_board.astype(np.float64).reshape(1, -1, 3) for v in views]
    img = [v.uv.astype(np.float64).reshape(1, -1, 2) for v in views]
    # the extrinsics re-solved each iteration and no skew: the model CameraIntrinsics holds
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    if fix_k3:
        flags |= cv2.fisheye.CALIB_FIX_K3 | cv2.fisheye.CALIB_FIX_K4
    _, K, D, rvecs, tvecs = cv2.fisheye.calibrate(obj, img, size, np.eye(3), np.zeros(4),
                                                  flags=flags, criteria=FISHEYE_CRITERIA)
    return K, D, list(rvecs), list(tvecs)


MIN_SHIFT_PX = 40.0
"""px: RMS displacement of the common corners below which a live view repeats a kept one."""


class ViewSelector:
    """Keeps views of a live stream whose board pose differs enough from every kept view.

    Without intrinsics the pose is not known yet, so its proxy is the board's image: the RMS
    displacement (px) of the corners a view shares with a kept one, which any change of
    position, distance, roll or tilt moves. Views sharing fewer than :data:`MIN_CORNERS`
    corners with every kept one (another part of the board) count as distinct.
    """

    def __init__(self, min_shift_px: float = MIN_SHIFT_PX) -> None:
        if not min_shift_px >= 0.0:
            raise ConfigError(f"ViewSelector: min_shift_px must be >= 0, got {min_shift_px}")
        self.min_shift_px = min_shift_px
        self.kept: list[BoardView] = []

    def shift_px(self, view: BoardView) -> float:
        """Smallest RMS corner displacement (px) from a kept view; inf if none is comparable."""
        best = float("inf")
        for k in self.kept:
            common, ia, ib = np.intersect1d(view.ids, k.ids, return_indices=True)
            if len(common) >= MIN_CORNERS:
                d = view.uv[ia] - k.uv[ib]
                best = min(best, float(np.sqrt(np.mean(np.sum(d * d, axis=1)))))
        return best

    def offer(self, view: BoardView) -> bool:
        """Keep ``view`` if it differs by :attr:`min_shift_px` from every kept view."""
        if self.shift_px(view) >= self.min_shift_px:
            self.kept.append(view)
            return True
        return False
