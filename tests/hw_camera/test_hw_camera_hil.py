"""Hardware-in-the-loop: the camera emulator serves the ``camera/image`` topic as MJPEG."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from tests.support.bus import Bus
from tests.support.procs import Proc

WAIT_S = 20.0
JPEG_TOL = 6.0


def test_camera_emulator_serves_bus_images(bus: Bus, run_service: Callable[..., Proc]) -> None:
    img = np.zeros((96, 128), np.uint8)
    cv2.rectangle(img, (20, 20), (100, 70), 200, -1)
    ok, png = cv2.imencode(".png", img)           # PNG on the bus: the emulator re-encodes it
    assert ok
    stop = threading.Event()

    def publish() -> None:
        while not stop.is_set():
            m = CompressedImage(format="png", data=png.tobytes(), frame_id="camera")
            m.timestamp.seconds, m.timestamp.nanos = divmod(time.time_ns(), 1_000_000_000)
            bus.publish("camera/image", m)
            stop.wait(1 / 30)

    t = threading.Thread(target=publish, daemon=True)
    t.start()
    try:
        cam = run_service("vision.camera_emulator", "source=bus", "port=0")
        url = None
        deadline = time.monotonic() + WAIT_S
        while url is None and time.monotonic() < deadline:
            url = next((line.split('"url": "')[1].split('"')[0] for line in
                        cam.output().splitlines() if '"url": "' in line), None)
            time.sleep(0.05)
        if url is None:
            pytest.fail(f"camera emulator printed no URL:\n{cam.output()}")
        cap = cv2.VideoCapture(url)
        ok, frame = cap.read()
        cap.release()
    finally:
        stop.set()
        t.join(2)
    assert ok and frame.shape[:2] == img.shape
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    assert float(np.mean(np.abs(grey.astype(float) - img))) < JPEG_TOL
