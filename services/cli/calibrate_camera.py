"""``tdacm calibrate camera --from-bus``: board views from the live ``camera/image`` topic.

The operator moves the board in front of the camera; a frame is kept only when its board
corners moved by ``--min-shift-px`` (RMS) from every kept view
(:class:`tdacm.calibration.camera.ViewSelector`), until ``--frames`` are kept or
``--timeout-s`` passes (then :class:`CalibrationError`, exit 2, nothing written).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any

import cv2
import numpy as np

from tdacm.calibration import camera as cc
from tdacm.errors import CalibrationError, TdacmError


def bus_views(
    args: argparse.Namespace, detector: cc.BoardDetector
) -> tuple[list[cc.BoardView], tuple[int, int]]:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from services.cli.bustools import open_bus
    from services.runtime.bus import decode, key

    latest: list[bytes] = []
    cond = threading.Condition()

    def on_image(sample: Any) -> None:
        try:
            m = decode(CompressedImage, sample.payload.to_bytes(), str(sample.encoding))
        except TdacmError:
            return
        with cond:
            latest[:] = [m.data]  # only the newest frame: detection may be slower than 30 Hz
            cond.notify()

    if args.frames < cc.MIN_VIEWS:
        raise CalibrationError(f"--frames: expected at least {cc.MIN_VIEWS}, got {args.frames}")
    selector = cc.ViewSelector(args.min_shift_px)
    size: tuple[int, int] | None = None
    session = open_bus(args, "tdacm calibrate camera")
    sub = session.declare_subscriber(key(args.robot, args.image_topic), on_image)
    print(
        f"camera calibration: show the board in {args.frames} different poses (move, tilt, fill the corners)",
        file=sys.stderr,
    )
    deadline = time.monotonic() + args.timeout_s
    seen = 0
    try:
        while len(selector.kept) < args.frames:
            with cond:
                if not latest:
                    cond.wait(0.2)
                data = latest.pop() if latest else None
            if time.monotonic() > deadline:
                raise CalibrationError(
                    f"camera capture: {len(selector.kept)} of {args.frames} "
                    f"distinct views in {args.timeout_s:g} s from {seen} "
                    f"frames on {args.image_topic}"
                )
            if data is None:
                continue
            img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
            if img is None:
                continue
            seen += 1
            wh = (img.shape[1], img.shape[0])
            if size is None:
                size = wh
            elif wh != size:
                raise CalibrationError(
                    f"{args.image_topic} changed size from {size[0]}x{size[1]} to {wh[0]}x{wh[1]}"
                )
            try:
                view = detector.detect(img)
            except CalibrationError:
                continue
            if selector.offer(view):
                print(
                    f"view {len(selector.kept)}/{args.frames} kept ({len(view.ids)} corners)",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        sub.undeclare()
        session.close()
    assert size is not None  # a view was kept, so a frame was decoded
    return selector.kept, size
