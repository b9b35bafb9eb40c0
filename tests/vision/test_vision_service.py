"""The vision service as a real process on a real router: topic and folder sources, capture mode."""

from __future__ import annotations

import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import ClassVar

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from schemas import runtime_pb2, vision_pb2
from tdacm.camera import CameraIntrinsics, to_json
from tdacm.lines import feature_error
from tdacm.render import line_truth, look_at, render
from tdacm.scene import SceneParams, build_scene

CAM = CameraIntrinsics()
LINE_TOL = 2e-3
"""(theta rad, rho normalised) vs ground truth: about 1 px."""
WAIT_S = 20.0
T_REF = look_at([0.0, -0.4, 1.0], [0.0, 0.0, 1.0])


def _pose(k: int) -> np.ndarray:
    return look_at([0.004 * k, -0.4 - 0.003 * k, 1.0 + 0.002 * k], [0.0, 0.0, 1.0])


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _image_msg(img: np.ndarray, stamp_ns: int) -> CompressedImage:
    m = CompressedImage(format="png", frame_id="camera", data=_png(img))
    m.timestamp.FromNanoseconds(stamp_ns)
    return m


def _check_against_truth(msg: vision_pb2.LineFeatures, scene, T: np.ndarray,
                         id_to_truth: dict[int, int]) -> None:
    truth = line_truth(scene, CAM, T)
    for ln in msg.lines:
        i = id_to_truth[ln.id]
        err = feature_error(truth.lines[i], [ln.theta, ln.rho])
        assert np.all(np.abs(err) < LINE_TOL), (ln, truth.lines[i])


def test_topic_source_lines_match_truth_and_bad_images_are_counted(
        run_service, bus, tmp_path) -> None:
    scene = build_scene(SceneParams())
    cam_file = tmp_path / "cam.json"
    cam_file.write_text(to_json(CAM))
    # s_d from the ground truth of the reference view, in the order of the scene's edges
    s_d = line_truth(scene, CAM, T_REF).lines.reshape(-1)
    proc = run_service("vision", "source=topic", "reference=features",
                       f"s_d={[float(v) for v in s_d]}", f"camera_file={cam_file}")
    lines_q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    health_q = bus.subscribe("health/vision", runtime_pb2.Health)
    got: dict[int, vision_pb2.LineFeatures] = {}
    stamps = {}
    deadline = time.monotonic() + WAIT_S
    k = 0
    while time.monotonic() < deadline and len(got) < 3:
        T = _pose(k % 5)
        stamp = 1_000_000_000 + k
        stamps[stamp] = T
        bus.publish("camera/image", _image_msg(render(scene, CAM, T), stamp))
        bus.publish("camera/image", CompressedImage(format="jpeg", data=b"not an image"))
        k += 1
        time.sleep(0.15)
        while not lines_q.empty():
            m = lines_q.get()
            got[m.header.stamp_ns] = m
    assert len(got) >= 3, proc.output()
    for stamp, m in got.items():
        assert stamp in stamps  # the stamp of the source frame
        assert m.n_reference == 3 and [ln.id for ln in m.lines] == [0, 1, 2]
        assert m.backend == "lsd" and m.latency_ns > 0
        _check_against_truth(m, scene, stamps[stamp], {0: 0, 1: 1, 2: 2})
    h = None
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        h = health_q.get(timeout=WAIT_S)
        if h.counters.get("bad_images", 0) > 0:
            break
    assert h is not None and h.counters["bad_images"] > 0
    assert proc.alive(), proc.output()


def test_folder_source_first_frame_reference(run_service, bus, tmp_path) -> None:
    scene = build_scene(SceneParams(triangle_style="outline"))
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(6):
        cv2.imwrite(str(folder / f"{k:03d}.png"), render(scene, CAM, _pose(k)))
    (folder / "notes.txt").write_text("ignored")
    q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    proc = run_service("vision", "source=folder", f"path={folder}", "rate_hz=10", "loop=false",
                       "reference=first_frame", "hfov_deg=60")
    seen: list[vision_pb2.LineFeatures] = []
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and len(seen) < 4:
        try:
            seen.append(q.get(timeout=1.0))
        except Exception:
            continue
    assert len(seen) >= 4, proc.output()
    # ids are those of the first frame's lines; map them to the truth through frame 0
    ref = seen[0]
    truth0 = line_truth(scene, CAM, _pose(ref.source_seq)).lines
    id_to_truth = {ln.id: int(np.argmin(np.abs(feature_error(truth0, np.tile(
        [ln.theta, ln.rho], (3, 1)))).sum(axis=1))) for ln in ref.lines}
    assert sorted(id_to_truth.values()) == [0, 1, 2]
    for m in seen:
        assert sorted(ln.id for ln in m.lines) == sorted(id_to_truth)
        _check_against_truth(m, scene, _pose(m.source_seq), id_to_truth)
    assert [m.source_seq for m in seen] == sorted(m.source_seq for m in seen)


def test_capture_mode_publishes_camera_image(run_service, bus, tmp_path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    img = render(build_scene(SceneParams()), CAM, T_REF)
    cv2.imwrite(str(folder / "a.png"), img)
    q = bus.subscribe("camera/image", CompressedImage)
    proc = run_service("vision", "mode=capture", "source=folder", f"path={folder}",
                       "loop=true", "rate_hz=20", "jpeg_quality=95")
    m = q.get(timeout=WAIT_S)
    assert m.format == "jpeg" and m.timestamp.ToNanoseconds() > 0
    dec = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert dec.shape == img.shape and np.mean(np.abs(dec.astype(float) - img)) < 3.0
    assert proc.alive(), proc.output()


def test_falling_behind_drops_to_newest_frame_and_counts(run_service, bus, tmp_path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    scene = build_scene(SceneParams())
    for k in range(3):
        cv2.imwrite(str(folder / f"{k}.png"), render(scene, CAM, _pose(k)))
    health_q = bus.subscribe("health/vision", runtime_pb2.Health)
    lines_q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    # unpaced, looping source: frames arrive faster than the lines pipeline runs
    proc = run_service("vision", "source=folder", f"path={folder}", "rate_hz=0", "loop=true")
    deadline = time.monotonic() + WAIT_S
    counters: dict[str, int] = {}
    while time.monotonic() < deadline and counters.get("frames_dropped", 0) == 0:
        counters = dict(health_q.get(timeout=WAIT_S).counters)
    assert counters.get("frames_dropped", 0) > 0, proc.output()
    assert counters["frames_captured"] > counters["frames_dropped"]
    m = lines_q.get(timeout=WAIT_S)
    assert len(m.lines) == 3


class _MjpegHandler(BaseHTTPRequestHandler):
    """A minimal MJPEG-over-HTTP camera (multipart/x-mixed-replace), as IP cameras serve."""

    frames: ClassVar[list[bytes]] = []

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
        self.end_headers()
        try:
            for k in range(400):
                jpg = self.frames[k % len(self.frames)]
                self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n"
                                 + f"Content-Length: {len(jpg)}\r\n\r\n".encode() + jpg + b"\r\n")
                time.sleep(0.05)
        except (BrokenPipeError, ConnectionResetError):
            pass

    def log_message(self, *args: object) -> None:
        pass


def test_http_mjpeg_source(run_service, bus) -> None:
    scene = build_scene(SceneParams())
    _MjpegHandler.frames = [cv2.imencode(".jpg", render(scene, CAM, _pose(k)),
                                         [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
                            for k in range(3)]
    server = ThreadingHTTPServer(("127.0.0.1", 0), _MjpegHandler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
        url = f"http://127.0.0.1:{server.server_address[1]}/stream.mjpg"
        proc = run_service("vision", "source=http", f"url={url}", "reference=first_frame")
        m = q.get(timeout=WAIT_S)
        assert len(m.lines) == 3, proc.output()
        assert m.n_reference == 3
    finally:
        server.shutdown()
        server.server_close()


def _write_avi(path, frames: list[np.ndarray], fps: float = 30.0) -> None:
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (w, h), isColor=True)
    assert vw.isOpened()
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if f.ndim == 2 else f)
    vw.release()


def test_property_read_back_reports_what_the_device_did_not_take(tmp_path) -> None:
    from services.vision.sources import check_properties, fourcc_code

    avi = tmp_path / "clip.avi"
    _write_avi(avi, [render(build_scene(SceneParams()), CAM, T_REF)] * 2)
    cap = cv2.VideoCapture(str(avi))
    assert cap.isOpened()
    ok = check_properties(cap, {cv2.CAP_PROP_FRAME_WIDTH: 640.0, cv2.CAP_PROP_FRAME_HEIGHT: 480.0,
                                cv2.CAP_PROP_FOURCC: float(fourcc_code("MJPG"))})
    assert ok == []
    bad = check_properties(cap, {cv2.CAP_PROP_FRAME_WIDTH: 1280.0,
                                 cv2.CAP_PROP_FOURCC: float(fourcc_code("YUYV"))})
    assert len(bad) == 2 and "width: asked 1280, got 640" in bad[0] and "YUYV" in bad[1]
    cap.release()


def test_video_file_source(run_service, bus, tmp_path) -> None:
    scene = build_scene(SceneParams())
    avi = tmp_path / "clip.avi"
    _write_avi(avi, [render(scene, CAM, _pose(k)) for k in range(8)])
    q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    proc = run_service("vision", "source=video", f"path={avi}", "rate_hz=15", "loop=true")
    m = q.get(timeout=WAIT_S)
    assert len(m.lines) == 3 and m.n_reference == 3, proc.output()


def test_reference_from_controller_topic(run_service, bus) -> None:
    from schemas import controller_pb2

    scene = build_scene(SceneParams())
    s_d = line_truth(scene, CAM, T_REF).lines.reshape(-1)
    q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    proc = run_service("vision", "source=topic", "reference=topic")
    ref = controller_pb2.Reference(s_d=[float(v) for v in s_d], line_ids=[5, 6, 7])
    deadline = time.monotonic() + WAIT_S
    got = None
    k = 0
    while time.monotonic() < deadline and got is None:
        bus.publish("controller/reference", ref)
        bus.publish("camera/image", _image_msg(render(scene, CAM, _pose(k % 3)), 10 + k))
        k += 1
        time.sleep(0.2)
        while not q.empty():
            got = q.get()
    assert got is not None, proc.output()
    assert [ln.id for ln in got.lines] == [5, 6, 7] and got.n_reference == 3
