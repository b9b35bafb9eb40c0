"""Decoded tdacm messages -> Rerun entities, decimated per entity, 1 kHz signals in columns.

One `RerunBridge` serves the live viewer service and the offline ``tdacm view FILE.mcap``
conversion: `handle(topic, msg)` per message, `flush()` at the end. Everything is logged on
the ``stamp`` timeline (header stamp / Foxglove timestamp, as a Unix timestamp).

Entities (world is z up; the camera's image plane uses the optical frame, RDF):

- ``world/uav`` (Transform3D + a box), ``world/arm/backbone`` (LineStrips3D), ``world/tip``,
  ``world/camera`` (Transform3D) with ``world/camera/image`` (Pinhole from ``camera/info``,
  the JPEG as EncodedImage, never decoded), ``.../detected`` (vision segments, px) and
  ``.../desired`` (the reference lines (theta, rho) drawn across the image through K) --
  from ``sim/truth``, ``camera/*``, ``vision/lines``, ``controller/reference``; once
  ``tf/frames`` is seen, the frames' poses come from it (``world/uav``, ``world/arm_base``,
  ``world/tip``, ``world/camera``, ``world/ft``, each with its axes), so the camera and its
  image are placed on the hardware stacks too, where there is no ``sim/truth``;
- ``world/wall`` and ``world/wall/target`` (the wall patch and the triangle, from
  `tdacm.scene.SceneParams`), ``world/mocap/<child>`` (``mocap/pose``);
- time series under ``plots/``: ``e_s``, ``e_s_norm`` (its norm), ``e_f``, ``f_n``, ``f_d``
  (the reference's f_dn), ``force`` (6 components), ``cmd/vehicle``, ``cmd/arm``,
  ``truth/normal_force``;
- ``health/<service>`` (TextLog): an entry each time a service's state or active faults change.

The layout the viewer opens with is `services.viewer.blueprint`.

Decimation: each entity has a minimum period of stamp time (images `image_hz`, 3D
`pose_hz`); a message inside it is skipped and counted. Scalars are never decimated but
buffered per entity and sent with ``send_columns`` once `batch` rows are waiting or `flush()`
is called, so memory stays bounded by entities x batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rerun as rr

from schemas import codec
from services.runtime.tf import edges_of
from tdacm.frames import PARENT, world_poses
from tdacm.lines import line_in_image, lines_in_camera
from tdacm.quat import R_to_quat, quat_to_R
from tdacm.scene import SceneParams, triangle_vertices_wall, wall_frame

STAMP = "stamp"
VEHICLE_CMD_NAMES = ["v_x", "v_y", "v_z", "yaw_rate"]
FORCE_NAMES = ["t_x", "t_y", "t_z", "f_x", "f_y", "f_z"]  # [angular; linear], N m and N
UAV_HALF_SIZE = (0.25, 0.25, 0.05)  # m, the box drawn for the multirotor
AXIS_LENGTH = 0.05  # m, the axes drawn at each frame of tf/frames
HEALTH_TOPICS = "health/*"



IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])  # x, y, z, w


def _shown(q: np.ndarray) -> np.ndarray:
    """The orientation drawn: an unset (all-zero) quaternion as the identity; any other as it
    came (a NaN too: the viewer shows what was sent)."""
    return q if q.any() else IDENTITY_Q


def _matrix(p: Any) -> np.ndarray:
    """A protobuf pose (position, orientation x y z w) as a (4, 4) transform (an unset
    orientation: the identity)."""
    pos, q = codec.decode_pose(p, finite=False)
    T = np.eye(4)
    if q.any():
        T[:3, :3] = quat_to_R(q)
    T[:3, 3] = pos
    return T


@dataclass
class BridgeStats:
    logged: int = 0
    decimated: int = 0
    scalar_rows: int = 0
    ignored: int = 0
    per_entity: dict[str, int] = field(default_factory=dict)


class _Scalars:
    """Rows of one scalar entity waiting for send_columns."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.t: list[int] = []
        self.v: list[list[float]] = []


class RerunBridge:
    """Maps messages to a `rr.RecordingStream`. Not thread-safe: call from one thread."""

    def __init__(self, rec: rr.RecordingStream, image_hz: float = 10.0, pose_hz: float = 30.0,
                 batch: int = 500, scene: SceneParams | None = None) -> None:
        self.rec = rec
        self.batch = batch
        self.stats = BridgeStats()
        self._min_period = {"image": int(1e9 / image_hz), "pose": int(1e9 / pose_hz)}
        self._last: dict[str, int] = {}
        self._scalars: dict[str, _Scalars] = {}
        self._K: np.ndarray | None = None
        self._wh = (640.0, 480.0)
        self._s_d: list[float] = []
        self._s_ids: list[int] = []
        # the camera and the UAV body in world, for drawing s_d (virtual camera) on the image
        self._T_w_cam: np.ndarray | None = None
        self._R_w_uav: np.ndarray | None = None
        self._tf_seen = False
        self._health_last: dict[str, tuple[str, tuple[str, ...]]] = {}
        self._handlers: dict[str, Callable[[Any, int], None]] = {
            "sim/truth": self._truth, "camera/info": self._info, "camera/image": self._image,
            "vision/lines": self._lines, "controller/reference": self._reference,
            "controller/status": self._status, "force/wrench": self._wrench,
            "vehicle/cmd": self._vehicle_cmd, "arm/cmd": self._arm_cmd,
            "mocap/pose": self._mocap, "vehicle/state": self._vehicle_state,
            "tf/frames": self._frames, HEALTH_TOPICS: self._health,
        }
        self._static_scene(scene or SceneParams())

    # -- plumbing ------------------------------------------------------------------------------
    def _due(self, entity: str, kind: str, t: int) -> bool:
        last = self._last.get(entity)
        if last is not None and 0 <= t - last < self._min_period[kind]:
            self.stats.decimated += 1
            return False
        self._last[entity] = t
        return True

    def _log(self, entity: str, t: int, *archetypes: Any) -> None:
        self.rec.set_time(STAMP, timestamp=t * 1e-9)
        for a in archetypes:
            self.rec.log(entity, a)
        self.stats.logged += 1
        self.stats.per_entity[entity] = self.stats.per_entity.get(entity, 0) + 1

    def _scalar(self, entity: str, t: int, values: list[float],
                names: list[str] | None = None) -> None:
        buf = self._scalars.get(entity)
        if buf is None or buf.width != len(values):
            if buf is not None:
                self._send(entity, buf)
            buf = self._scalars[entity] = _Scalars(len(values))
            if names is None:
                names = [str(i) for i in range(len(values))] if len(values) > 1 else None
            if names:
                self.rec.log(entity, rr.SeriesLines(names=names), static=True)
        buf.t.append(t)
        buf.v.append(values)
        if len(buf.t) >= self.batch:
            self._send(entity, buf)

    def _send(self, entity: str, buf: _Scalars) -> None:
        if not buf.t:
            return
        t = np.asarray(buf.t, dtype=np.int64)
        v = np.asarray(buf.v, dtype=np.float64)
        self.rec.send_columns(entity, indexes=[rr.TimeColumn(STAMP, timestamp=t * 1e-9)],
                              columns=rr.Scalars.columns(scalars=v if v.shape[1] > 1
                                                         else v[:, 0]))
        self.stats.scalar_rows += len(buf.t)
        buf.t.clear()
        buf.v.clear()

    def flush(self) -> None:
        """Send every buffered scalar row."""
        for entity, buf in self._scalars.items():
            self._send(entity, buf)

    def topics(self) -> list[str]:
        """The relative topics this bridge draws (``health/*``: every service's health)."""
        return list(self._handlers)

    def wants(self, topic: str) -> bool:
        """Whether `handle` draws the relative ``topic``."""
        return topic in self._handlers or topic.startswith("health/")

    def handle(self, topic: str, msg: Any) -> None:
        """Log one decoded message of `topic` (unknown topics are counted and ignored)."""
        h = self._handlers.get(HEALTH_TOPICS if topic.startswith("health/") else topic)
        if h is None:
            self.stats.ignored += 1
            return
        h(msg, codec.stamp_ns(msg))

    # -- static scene --------------------------------------------------------------------------
    def _static_scene(self, p: SceneParams) -> None:
        T = wall_frame(p)
        u0, u1, v0, v1 = p.extent_m

        def w(uv: tuple[float, float]) -> list[float]:
            return list(T[:3, 3] + uv[0] * T[:3, 0] + uv[1] * T[:3, 1])

        quad = [w((u0, v0)), w((u1, v0)), w((u1, v1)), w((u0, v1))]
        self.rec.log("world/wall", rr.Mesh3D(vertex_positions=quad,
                                             triangle_indices=[[0, 1, 2], [0, 2, 3]],
                                             vertex_colors=[[200, 200, 200, 140]] * 4),
                     static=True)
        tri = [w((float(a), float(b))) for a, b in triangle_vertices_wall(p)]
        self.rec.log("world/wall/target", rr.LineStrips3D([[*tri, tri[0]]],
                                                          colors=[[20, 20, 20]], radii=0.004),
                     static=True)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("world/uav/body", rr.Boxes3D(half_sizes=[UAV_HALF_SIZE],
                                                  colors=[[60, 120, 220]]), static=True)

    # -- topics --------------------------------------------------------------------------------
    @staticmethod
    def _pose(p: Any) -> rr.Transform3D:
        pos, q = codec.decode_pose(p, finite=False)
        return rr.Transform3D(translation=pos, quaternion=_shown(q))

    def _truth(self, m: Any, t: int) -> None:
        self._scalar("plots/truth/normal_force", t, [m.normal_force])
        if not self._due("world/arm", "pose", t):
            return
        if not self._tf_seen:  # a log from before tf/frames: the frames from the truth
            self._log("world/uav", t, self._pose(m.uav))
            self._log("world/tip", t, self._pose(m.tip))
            self._log("world/camera", t, self._pose(m.camera))
            self._T_w_cam, self._R_w_uav = _matrix(m.camera), _matrix(m.uav)[:3, :3]
        if len(m.backbone):
            pts = codec.decode_backbone(m, finite=False)
            self._log("world/arm/backbone", t, rr.LineStrips3D([pts], colors=[[230, 120, 30]],
                                                               radii=0.006))

    def _frames(self, m: Any, t: int) -> None:
        try:
            poses = world_poses(tuple(edges_of(m)))
        except Exception:  # an edge whose parent is not reached from world: not drawn
            self.stats.ignored += 1
            return
        if not self._tf_seen:
            self._tf_seen = True
            axes = rr.Arrows3D(vectors=np.eye(3) * AXIS_LENGTH,
                               colors=[[230, 40, 40], [40, 200, 40], [40, 80, 230]])
            for frame in PARENT:
                self.rec.log(f"world/{frame}/axes", axes, static=True)
        if "camera" in poses and "uav" in poses:
            self._T_w_cam, self._R_w_uav = poses["camera"], poses["uav"][:3, :3]
        if not self._due("world/tf", "pose", t):
            return
        for frame in PARENT:
            T = poses.get(frame)
            if T is not None:
                self._log(f"world/{frame}", t,
                          rr.Transform3D(translation=T[:3, 3], quaternion=R_to_quat(T[:3, :3])))

    def _health(self, m: Any, t: int) -> None:
        active = tuple(sorted(f.name for f in m.faults if f.active))
        key = (m.state, active)
        if self._health_last.get(m.service) == key:
            return
        self._health_last[m.service] = key
        text = f"{m.service}: {m.state}" + (f"; faults: {', '.join(active)}" if active else "")
        details = [f"{f.name}: {f.detail}" for f in m.faults if f.active and f.detail]
        level = "WARN" if active or m.state not in ("running", "starting") else "INFO"
        self._log(f"health/{m.service or 'unnamed'}", t,
                  rr.TextLog(text + ("\n" + "\n".join(details) if details else ""), level=level))

    def _vehicle_state(self, m: Any, t: int) -> None:
        if self._due("world/uav_state", "pose", t):
            self._log("world/uav_state", t, self._pose(m.pose))

    def _mocap(self, m: Any, t: int) -> None:
        for tr in m.transforms:
            entity = f"world/mocap/{tr.child_frame_id or 'unnamed'}"
            if not self._due(entity, "pose", t):
                continue
            p, q = codec.decode_transform(tr, finite=False)
            self._log(entity, t, rr.Transform3D(translation=p, quaternion=_shown(q)))

    def _info(self, m: Any, t: int) -> None:
        if len(m.K) != 9:
            return
        K = codec.decode_camera_matrix(m, finite=False)
        wh = (float(m.width), float(m.height))
        if self._K is not None and np.array_equal(K, self._K) and wh == self._wh:
            return
        self._K, self._wh = K, wh
        self._log("world/camera/image", t, rr.Pinhole(image_from_camera=K, resolution=list(wh),
                                                      camera_xyz=rr.ViewCoordinates.RDF))

    def _image(self, m: Any, t: int) -> None:
        if not self._due("world/camera/image", "image", t):
            return
        fmt = (m.format or "jpeg").lower()
        media = "image/png" if "png" in fmt else "image/jpeg"
        self._log("world/camera/image", t, rr.EncodedImage(contents=m.data, media_type=media))
        self._desired(t)  # at the camera's newest attitude

    def _lines(self, m: Any, t: int) -> None:
        if not self._due("world/camera/image/detected", "image", t):
            return
        ls = codec.decode_lines(m, finite=False)
        self._log("world/camera/image/detected", t, rr.LineStrips2D(
            ls.segments_px.tolist(), colors=[[40, 220, 40]], radii=1.5,
            labels=[str(i) for i in ls.ids]))

    def _reference(self, m: Any, t: int) -> None:
        r = codec.decode_reference(m, finite=False)
        self._s_d, self._s_ids = r.s_d.tolist(), list(r.ids)
        self._scalar("plots/f_d", t, [r.f_dn])
        self._desired(t)

    def _desired(self, t: int) -> None:
        """s_d over the image: the references are in the virtual camera, so they are turned
        into the real camera at its newest pose (tf/frames) before they are drawn."""
        if self._K is None or len(self._s_d) < 2 or not self._due("world/camera/image/desired", "image", t):
            return
        s = np.asarray(self._s_d, dtype=float)
        if self._T_w_cam is not None and self._R_w_uav is not None:
            s = lines_in_camera(s, self._T_w_cam, self._R_w_uav).reshape(-1)
        strips, labels = [], []
        ids = self._s_ids or list(range(len(s) // 2))
        for k in range(len(s) // 2):
            seg = line_in_image(s[2 * k], s[2 * k + 1], self._K, *self._wh)
            if seg is not None:
                strips.append(seg.tolist())
                labels.append(f"d{ids[k] if k < len(ids) else k}")
        self._log("world/camera/image/desired", t, rr.LineStrips2D(
            strips, colors=[[230, 40, 40]], radii=1.0, labels=labels))

    def _status(self, m: Any, t: int) -> None:
        v = codec.decode_status_vectors(m, finite=False)
        e_s = v.e_s.tolist()
        if e_s:
            names = [f"{'theta' if i % 2 == 0 else 'rho'}_{i // 2}" for i in range(len(e_s))]
            self._scalar("plots/e_s", t, e_s, names)
            self._scalar("plots/e_s_norm", t, [math.sqrt(sum(e * e for e in e_s))])
        self._scalar("plots/e_f", t, [m.e_f])
        self._scalar("plots/f_n", t, [m.f_n])
        if len(v.q_dot_des):
            self._scalar("plots/cmd/q_dot_des", t, v.q_dot_des.tolist())

    def _wrench(self, m: Any, t: int) -> None:
        F = codec.decode_wrench(m.wrench, finite=False)  # a NaN is plotted, as it came
        self._scalar("plots/force", t, F.as_vector().tolist(), FORCE_NAMES)

    def _vehicle_cmd(self, m: Any, t: int) -> None:
        v = codec.decode_vector3(m.velocity, finite=False, what="VehicleCommand.velocity")
        self._scalar("plots/cmd/vehicle", t, [*v.tolist(), m.yaw_rate], VEHICLE_CMD_NAMES)

    def _arm_cmd(self, m: Any, t: int) -> None:
        _, values = codec.decode_arm_command(m, finite=False)
        if len(values):
            self._scalar("plots/cmd/arm", t, values.tolist())
