"""The MJPEG camera emulator in its own process, read by OpenCV and by a raw HTTP client."""

from __future__ import annotations

import itertools
import json
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

GREY_LEVELS = (30, 90, 150, 210)
JPEG_TOL = 6.0   # mean abs difference (grey levels) allowed by JPEG at quality 90


class Camera:
    def __init__(self, *sets: str) -> None:
        args = [sys.executable, "-m", "services.vision.camera_emulator", "--set",
                "log_level=WARNING", *[a for s in sets for a in ("--set", s)]]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"camera emulator did not start: rc={self.proc.wait(5)}")
        info = json.loads(line)
        self.url, self.port = info["url"], info["port"]

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def make_folder(tmp: Path) -> Path:
    for i, g in enumerate(GREY_LEVELS):
        img = np.full((120, 160), g, np.uint8)
        cv2.putText(img, str(i), (60, 80), cv2.FONT_HERSHEY_SIMPLEX, 2, 255 - g, 3)
        cv2.imwrite(str(tmp / f"frame_{i:03d}.png"), img)
    return tmp


def nearest(img: np.ndarray, refs: list[np.ndarray]) -> tuple[int, float]:
    g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    errs = [float(np.mean(np.abs(g.astype(float) - r.astype(float)))) for r in refs]
    return int(np.argmin(errs)), min(errs)


@pytest.fixture(scope="module")
def folder_camera(tmp_path_factory: pytest.TempPathFactory
                  ) -> Iterator[tuple[Camera, list[np.ndarray]]]:
    d = make_folder(tmp_path_factory.mktemp("frames"))
    refs = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(d.glob("*.png"))]
    cam = Camera("source=folder", f"path={d}", "fps=60")
    yield cam, refs
    cam.close()


def test_opencv_reads_the_folder_in_order(folder_camera: tuple[Camera, list[np.ndarray]]) -> None:
    cam, refs = folder_camera
    cap = cv2.VideoCapture(cam.url)
    assert cap.isOpened()
    seen = []
    for _ in range(12):
        ok, img = cap.read()
        assert ok
        idx, err = nearest(img, refs)
        assert err < JPEG_TOL
        seen.append(idx)
    cap.release()
    steps = {(b - a) % len(refs) for a, b in itertools.pairwise(seen)}
    assert steps <= {0, 1, 2}          # in order, looping (a slow reader may skip one)
    assert len(set(seen)) == len(refs)


def test_multipart_parts_carry_length_and_frame_index(
        folder_camera: tuple[Camera, list[np.ndarray]]) -> None:
    cam, _ = folder_camera
    s = socket.create_connection(("127.0.0.1", cam.port), timeout=5)
    s.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
    f = s.makefile("rb")
    status = f.readline()
    assert b"200" in status
    headers = {}
    while (line := f.readline().strip()):
        k, _, v = line.decode().partition(":")
        headers[k.lower()] = v.strip()
    assert headers["content-type"].startswith("multipart/x-mixed-replace; boundary=")
    boundary = headers["content-type"].split("boundary=")[1]
    indices = []
    for _ in range(5):
        assert f.readline().strip() == f"--{boundary}".encode()
        part = {}
        while (line := f.readline().strip()):
            k, _, v = line.decode().partition(":")
            part[k.lower()] = v.strip()
        data = f.read(int(part["content-length"]))
        assert part["content-type"] == "image/jpeg" and data[:2] == b"\xff\xd8"
        assert f.readline() == b"\r\n"
        indices.append(int(part["x-frame-index"]))
    s.close()
    assert indices == sorted(set(indices))


def test_video_and_render_sources(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for g in GREY_LEVELS:
        w.write(np.full((120, 160, 3), g, np.uint8))
    w.release()
    for sets in (("source=video", f"path={path}"), ("source=render",)):
        cam = Camera(*sets)
        try:
            cap = cv2.VideoCapture(cam.url)
            ok, img = cap.read()
            cap.release()
        finally:
            cam.close()
        assert ok and img is not None
        if sets[0] == "source=video":
            assert img.shape[:2] == (120, 160)
            assert min(abs(float(img.mean()) - g) for g in GREY_LEVELS) < JPEG_TOL
        else:
            assert img.shape[:2] == (480, 640) and img.std() > 10   # a target, not a blank frame


def test_missing_folder_is_a_configuration_error(tmp_path: Path) -> None:
    from services.vision.camera_emulator import main

    assert main(["--set", "source=folder", "--set", f"path={tmp_path}"]) == 2
    assert main(["--set", "source=video", "--set", f"path={tmp_path / 'none.avi'}"]) == 2
