"""Synthetic calibration data made by tdacm's own renderer: a board texture on the scene's wall.

The board image (``tdacm.calibration.camera.board_image``) replaces the wall texture of a
:class:`tdacm.scene.Scene` whose wall frame is the world frame; ``tdacm.render.render`` then
draws it through the true intrinsics, distortion included, at known board poses.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import cv2
import numpy as np

from tdacm.calibration.camera import BoardSpec, board_image
from tdacm.camera import CameraIntrinsics
from tdacm.render import look_at, render
from tdacm.scene import RenderEffects, SceneParams, build_scene

PX_PER_SQUARE = 160
"""Texture resolution: 160 texels a square (a 0.03 m square is 50-90 px in the views)."""

# Board frame (OpenCV: x right, y down, z into the board) in the wall (= world) frame (z toward
# the camera, v up): a half turn about x.
T_W_BOARD = np.diag([1.0, -1.0, -1.0, 1.0])


@lru_cache(maxsize=4)
def board_scene(spec: BoardSpec):
    """A scene whose wall shows the board, its top-left corner at the world origin (cached:
    building one costs a few tenths of a second)."""
    base = build_scene(SceneParams())
    tex = board_image(spec, PX_PER_SQUARE)
    s = PX_PER_SQUARE / spec.square_m  # texels per m
    # wall (u, v) -> texel (col, row), pixel-centre convention as build_scene's
    A = np.array([[s, 0.0, -0.5], [0.0, -s, -0.5], [0.0, 0.0, 1.0]])
    levels = [tex]
    while min(levels[-1].shape[:2]) >= 64 and len(levels) < 8:
        levels.append(cv2.pyrDown(levels[-1]))
    for lv in levels:
        lv.setflags(write=False)
    params = dataclasses.replace(base.params, wall_color=255.0, background=90.0)
    return dataclasses.replace(base, params=params, T_w_wall=np.eye(4), texture=tuple(levels),
                               A_tex_wall=A)


def board_centre_w(spec: BoardSpec) -> np.ndarray:
    c, r = spec.squares
    return np.array([c * spec.square_m / 2, -r * spec.square_m / 2, 0.0])


def view_poses(spec: BoardSpec, n: int, rng: np.random.Generator,
               distance_m: tuple[float, float] = (0.28, 0.42),
               tilt_deg: tuple[float, float] = (10.0, 40.0),
               aim_m: tuple[float, float] = (0.04, 0.03)) -> list[np.ndarray]:
    """``n`` camera poses ``T_w_cam`` that look at the board from tilted directions, aimed at
    a point up to ``aim_m`` (x, y; m) off the board's centre."""
    centre = board_centre_w(spec)
    poses = []
    for _ in range(n):
        tilt = math.radians(rng.uniform(*tilt_deg))
        az = rng.uniform(0.0, 2 * math.pi)
        d = rng.uniform(*distance_m)
        eye = centre + d * np.array([math.sin(tilt) * math.cos(az),
                                     math.sin(tilt) * math.sin(az), math.cos(tilt)])
        # aim off centre so the board visits the image corners, where distortion shows
        target = centre + np.array([rng.uniform(-aim_m[0], aim_m[0]),
                                    rng.uniform(-aim_m[1], aim_m[1]), 0.0])
        roll = rng.uniform(-math.pi, math.pi)
        up = np.array([math.cos(roll), math.sin(roll), 0.0])
        poses.append(look_at(eye, target, up))
    return poses


def render_views(spec: BoardSpec, cam: CameraIntrinsics, poses: list[np.ndarray],
                 rng: np.random.Generator, noise_dn: float = 2.0) -> list[np.ndarray]:
    """uint8 grey images of the board from ``poses`` (``T_w_cam``), with sensor noise."""
    scene = board_scene(spec)
    fx = RenderEffects(noise_sigma=noise_dn)
    return [render(scene, cam, T, rng, effects=fx) for T in poses]
