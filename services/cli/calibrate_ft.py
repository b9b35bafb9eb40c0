"""Where ``tdacm calibrate ft`` gets its samples at rest: a samples.json file, the spells at rest
of a recording (``--log``), or the guided capture on the live bus (``--from-bus``: wrenches from
``force/wrench``, the sensor's orientation from ``mocap/pose``, a progress line per kept
orientation). Each returns (R_world_ft (n, 3, 3), wrenches (n, 6) [angular; linear]); the solve
and the file are :mod:`services.cli.calibrate`'s."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas import codec
from services.cli.bustools import open_bus
from tdacm.calibration import ft as ftc
from tdacm.errors import CalibrationError, TdacmError

log = logging.getLogger("tdacm.calibrate")


def read_samples(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, list):
        raise CalibrationError(f"{path}: expected a list of samples, got {type(data).__name__}")
    R, W = [], []
    for i, s in enumerate(data):
        if not isinstance(s, dict) or "R_world_ft" not in s or "wrench" not in s:
            raise CalibrationError(f"{path}: sample {i}: expected keys R_world_ft and wrench")
        try:
            r = np.asarray(s["R_world_ft"], dtype=np.float64)
            w = np.asarray(s["wrench"], dtype=np.float64)
        except (TypeError, ValueError):
            raise CalibrationError(f"{path}: sample {i}: R_world_ft and wrench must be lists "
                                   f"of numbers") from None
        if r.shape != (3, 3) or w.shape != (6,):
            raise CalibrationError(f"{path}: sample {i}: expected a 3x3 R_world_ft and 6 wrench "
                                   f"values, got {r.shape} and {w.shape}")
        R.append(r)
        W.append(w)
    if not R:
        raise CalibrationError(f"{path}: no samples")
    return np.stack(R), np.stack(W)


def log_samples(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    from services.runtime.logfile import LogFile
    from tdacm.quat import quat_to_R

    lf = LogFile(args.log)
    R_tip_ft = quat_to_R(np.asarray(args.tip_ft_quat, dtype=np.float64) /
                         np.linalg.norm(args.tip_ft_quat))
    tw, W, tp, R = [], [], [], []
    frames: set[str] = set()
    for m in lf.messages([args.wrench_topic, args.pose_topic]):
        msg = lf.decode(m)
        if m.topic == args.wrench_topic:
            if msg.header.frame_id != "ft":
                raise CalibrationError(f"{args.log}: {args.wrench_topic} is in frame "
                                       f"{msg.header.frame_id!r}; record it with the force "
                                       f"service's frame_id: ft")
            tw.append(m.log_time * 1e-9)
            W.append(codec.decode_wrench(msg.wrench, finite=False).as_vector())  # as logged
            continue
        for tf in msg.transforms:
            frames.add(tf.child_frame_id)
            if tf.child_frame_id == args.frame:
                tp.append(m.log_time * 1e-9)
                R.append(quat_to_R(codec.decode_quaternion(tf.rotation, finite=False)) @ R_tip_ft)
    if not tw or not tp:
        raise CalibrationError(f"{args.log}: expected {args.wrench_topic} and "
                               f"{args.pose_topic} with frame {args.frame!r}, got {len(tw)} "
                               f"wrenches and {len(tp)} poses (frames seen: {sorted(frames)})")
    Rs, Ws = ftc.rest_samples(tw, W, tp, R, min_rest_s=args.min_rest_s)
    log.info("%s: %d spells at rest from %d wrenches and %d poses", args.log, len(Rs), len(tw),
             len(tp))
    return Rs, Ws


def _progress(st: ftc.CaptureStatus, tty: bool) -> str:
    n = 20
    done = int(n * min(st.held_s / st.hold_s, 1.0)) if st.state in ("holding", "kept") else 0
    bar = "#" * done + "-" * (n - done)
    say = {"moving": "move the tip to a new orientation and hold it still",
           "holding": "holding", "kept": "kept: now move to a new orientation",
           "too_close": "too close to a kept orientation: tilt further",
           "unsteady": "the force varies: hold still, touch nothing", "done": "done"}[st.state]
    line = f"[{bar}] {st.kept}/{st.wanted} orientations | {say}"
    if st.state == "holding":
        line += f" {st.held_s:.1f}/{st.hold_s:.1f} s"
    return f"\r{line:<100}" if tty else line


def bus_samples(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    from schemas import force_pb2
    from services.runtime.bus import decode, key
    from tdacm.quat import quat_to_R

    cap = ftc.GuidedCapture(args.orientations, args.hold_s, args.min_angle_deg)
    R_tip_ft = quat_to_R(np.asarray(args.tip_ft_quat, dtype=np.float64) /
                         np.linalg.norm(args.tip_ft_quat))
    lock = threading.Lock()
    wrong_frame: list[str] = []

    def on_wrench(sample: Any) -> None:
        try:
            m = decode(force_pb2.WrenchStamped, sample.payload.to_bytes(), str(sample.encoding))
        except TdacmError:
            return
        if m.header.frame_id != "ft":
            wrong_frame.append(m.header.frame_id)
            return
        try:
            F = codec.decode_wrench(m.wrench)
        except TdacmError:
            return
        with lock:
            cap.add_wrench(time.monotonic(), F.as_vector())

    def on_pose(sample: Any) -> None:
        try:
            m = decode(FrameTransforms, sample.payload.to_bytes(), str(sample.encoding))
        except TdacmError:
            return
        for tf in m.transforms:
            if tf.child_frame_id == args.frame:
                try:
                    q = codec.decode_quaternion(tf.rotation)
                except TdacmError:
                    return
                with lock:
                    cap.add_pose(time.monotonic(), quat_to_R(q) @ R_tip_ft)

    session = open_bus(args, "tdacm calibrate ft")
    subs = [session.declare_subscriber(key(args.robot, args.wrench_topic), on_wrench),
            session.declare_subscriber(key(args.robot, args.pose_topic), on_pose)]
    tty = sys.stderr.isatty()
    print(f"F/T calibration: hold the tip still in {args.orientations} orientations whose "
          f"tool direction differs by {args.min_angle_deg:g} deg or more, {args.hold_s:g} s "
          f"each; touch nothing on the tool", file=sys.stderr)
    deadline = time.monotonic() + args.timeout_s
    last = ""
    try:
        while True:
            with lock:
                st = cap.step(time.monotonic())
            if wrong_frame:
                raise CalibrationError(f"{args.wrench_topic} is in frame {wrong_frame[0]!r}; "
                                       f"run the force service with frame_id: ft and no "
                                       f"calibration_file")
            line = _progress(st, tty)
            if tty or line != last:
                print(line, end="" if tty else "\n", file=sys.stderr, flush=True)
                last = line
            if st.state == "done":
                break
            if time.monotonic() > deadline:
                raise CalibrationError(f"F/T capture: {st.kept} of {st.wanted} orientations "
                                       f"held in {args.timeout_s:g} s (last: {st.state})")
            time.sleep(0.05)
    finally:
        if tty:
            print(file=sys.stderr)
        for sub in subs:
            sub.undeclare()
        session.close()
    return cap.samples()
