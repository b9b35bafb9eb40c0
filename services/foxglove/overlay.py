"""The detected and desired lines as a Foxglove ``ImageAnnotations`` over the camera image.

Foxglove's Image panel draws ``foxglove.ImageAnnotations`` and not tdacm's ``LineFeatures``,
so the bridge makes one annotation message per ``vision/lines`` message, on its own channel
``vision/annotations`` (made by the bridge; it is not on the bus):

- detected lines (green): each line's segment as the extractor found it, px;
- desired lines (red): each (theta, rho) pair of the newest ``controller/reference`` ``s_d``
  drawn across the image through the newest ``camera/info`` K (``tdacm.lines.line_in_image``,
  distortion ignored), labelled with its reference line id. ``s_d`` is in the controller's
  virtual camera; once ``tf/frames`` gives the camera and the UAV, it is turned into the real
  camera first (``tdacm.lines.lines_in_camera``), so it lies where the lines must come to.

The annotation carries the lines' stamp (their source frame's capture stamp), so the Image
panel can match it to its frame.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

from schemas import codec, controller_pb2, vision_pb2
from services.runtime.tf import edges_of
from tdacm.frames import world_poses
from tdacm.lines import line_in_image, lines_in_camera

TOPIC = "vision/annotations"
DETECTED = Color(r=0.16, g=0.86, b=0.16, a=1.0)
DESIRED = Color(r=0.9, g=0.16, b=0.16, a=1.0)
INPUTS = ("camera/info", "controller/reference", "vision/lines", "tf/frames")
"""The bus topics the overlay reads."""


class LineOverlay:
    """Keeps the newest camera calibration and reference; turns lines into annotations."""

    def __init__(self, thickness_px: float = 2.0) -> None:
        self.thickness_px = thickness_px
        self._K: np.ndarray | None = None
        self._size = (0.0, 0.0)
        self._s_d: list[float] = []
        self._ids: list[int] = []
        self._T_w_cam: np.ndarray | None = None
        self._R_w_uav: np.ndarray | None = None

    def on_camera_info(self, m: CameraCalibration) -> None:
        if len(m.K) == 9 and m.width > 0 and m.height > 0:
            self._K = codec.decode_camera_matrix(m, finite=False)
            self._size = (float(m.width), float(m.height))

    def on_frames(self, m: FrameTransforms) -> None:
        """The newest camera and UAV poses in world (a tree that does not reach them: kept)."""
        try:
            poses = world_poses(tuple(edges_of(m)))
        except Exception:
            return
        if "camera" in poses and "uav" in poses:
            self._T_w_cam, self._R_w_uav = poses["camera"], poses["uav"][:3, :3]

    def on_reference(self, m: controller_pb2.Reference) -> None:
        r = codec.decode_reference(m, finite=False)
        self._s_d, self._ids = r.s_d.tolist(), list(r.ids)

    def annotations(self, m: vision_pb2.LineFeatures) -> ImageAnnotations:
        """The annotation of one ``vision/lines`` message (desired lines once K is known)."""
        out = ImageAnnotations()
        t = int(m.header.stamp_ns)
        out.timestamp.FromNanoseconds(t)
        if m.lines:
            pts = out.points.add(type=PointsAnnotation.LINE_LIST, thickness=self.thickness_px)
            pts.timestamp.FromNanoseconds(t)
            pts.outline_color.CopyFrom(DETECTED)
            for (x1, y1), (x2, y2) in codec.decode_lines(m, finite=False).segments_px.tolist():
                pts.points.add(x=x1, y=y1)
                pts.points.add(x=x2, y=y2)
        if self._K is not None and len(self._s_d) >= 2:
            self._desired(out, t)
        return out

    def _desired(self, out: ImageAnnotations, t: int) -> None:
        assert self._K is not None
        pts = out.points.add(type=PointsAnnotation.LINE_LIST, thickness=self.thickness_px / 2)
        pts.timestamp.FromNanoseconds(t)
        pts.outline_color.CopyFrom(DESIRED)
        s = np.asarray(self._s_d, dtype=np.float64)
        if self._T_w_cam is not None and self._R_w_uav is not None:
            s = lines_in_camera(s, self._T_w_cam, self._R_w_uav).reshape(-1)
        for k in range(len(s) // 2):
            seg = line_in_image(s[2 * k], s[2 * k + 1], self._K, *self._size)
            if seg is None:
                continue
            pts.points.add(x=float(seg[0, 0]), y=float(seg[0, 1]))
            pts.points.add(x=float(seg[1, 0]), y=float(seg[1, 1]))
            label = out.texts.add(text=f"d{self._ids[k] if k < len(self._ids) else k}", font_size=12.0)
            label.timestamp.FromNanoseconds(t)
            label.position.x, label.position.y = float(seg[0, 0]), float(seg[0, 1])
            label.text_color.CopyFrom(DESIRED)
