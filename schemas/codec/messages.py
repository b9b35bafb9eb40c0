"""The stamped tdacm messages <-> numpy, :mod:`tdacm.spatial` and small frozen dataclasses.

Builders (``wrench_stamped``, ``vehicle_state``, ``arm_state``, ...) return a new message with
its header filled (stamp in int ns of the run's clock, frame); decoders return arrays or a
dataclass. The conventions of :mod:`schemas.codec.geometry` hold: ``finite=True`` raises
``DecodeError`` on a NaN or an infinity, a wrong shape raises ``ShapeError``. The sim's outputs
(``sim_truth``, ``clock``, ``image``, ``camera_info``) are here too, so that every service
encodes through one module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message
from numpy.typing import ArrayLike, NDArray

from schemas import arm_pb2, controller_pb2, force_pb2, sim_pb2, vehicle_pb2, vision_pb2
from schemas.codec.geometry import (
    decode_vector3,
    encode_header,
    encode_pose,
    encode_pose_matrix,
    encode_timestamp,
    encode_transform,
    encode_twist,
    encode_vector3,
    encode_wrench,
    pose_parts,
)
from tdacm.control.events import ReferenceEvent
from tdacm.errors import DecodeError, ShapeError
from tdacm.spatial import Twist, Wrench

if TYPE_CHECKING:  # types only: the codec loads no model
    from tdacm.actuators import PlantState
    from tdacm.camera import CameraIntrinsics
    from tdacm.model.system import Observation

Array = NDArray[np.float64]


def _floats(a: ArrayLike) -> list[float]:
    return np.asarray(a, dtype=np.float64).reshape(-1).tolist()


def _values(what: str, values: object, finite: bool) -> Array:
    a = np.array(values, dtype=np.float64)
    if finite and not np.isfinite(a).all():
        raise DecodeError(f"non-finite {what}: {a.tolist()}")
    return a


def decode_doubles(m: Message, name: str, *, finite: bool = True) -> Array:
    """A repeated double field ``m.<name>`` -> (n,) float64, in the field's unit (the .proto
    says it: ``ArmState.q`` strains, ``ArmCommand.values`` the mode's unit, ``K`` px, ...);
    ``DecodeError`` naming ``<Type>.<name>`` on a NaN or an infinity unless ``finite=False``.
    The messages with a layout of their own have their decoder (``decode_reference``,
    ``decode_arm_state``, ...); this is the one read of a plain vector field."""
    return _values(f"{m.DESCRIPTOR.name}.{name}", getattr(m, name), finite)


# ---------------------------------------------------------------------------------- force
def wrench_stamped(t_ns: int, F: Wrench, frame_id: str = "ft", status: int = 0,
                   device_seq: int = 0) -> force_pb2.WrenchStamped:
    """``force/wrench``: ``F`` (N m, N) in ``frame_id`` (ft or tip), sensed at ``t_ns``."""
    m = force_pb2.WrenchStamped(status=status, device_seq=device_seq)
    encode_header(m.header, t_ns, frame_id)
    encode_wrench(m.wrench, F)
    return m


# ---------------------------------------------------------------------------------- vehicle
def vehicle_state(t_ns: int, position: ArrayLike, quaternion: ArrayLike, twist: Twist,
                  velocity_world: ArrayLike, *, mode: str, armed: bool, offboard: bool,
                  link_ok: bool, battery_voltage: float = 0.0) -> vehicle_pb2.VehicleState:
    """``vehicle/state``: the uav pose in world (m; x, y, z, w), its body twist in ``uav``
    (rad/s, m/s), its velocity in world (m/s), and the autopilot's flags."""
    m = vehicle_pb2.VehicleState(mode=mode, armed=armed, offboard=offboard, link_ok=link_ok,
                                 battery_voltage=battery_voltage)
    encode_header(m.header, t_ns, "world")
    encode_pose(m.pose, position, quaternion)
    encode_twist(m.twist, twist)
    encode_vector3(m.velocity_world, velocity_world)
    return m


def vehicle_command(t_ns: int, velocity: ArrayLike | None, yaw_rate: float = 0.0, *,
                    hold: bool = False,
                    frame: int = vehicle_pb2.VehicleCommand.WORLD) -> vehicle_pb2.VehicleCommand:
    """``vehicle/cmd``: velocity (3,) m/s in ``frame`` (WORLD or the yaw-aligned BODY), yaw
    rate rad/s about world z, or a zero-velocity ``hold`` (``velocity`` None: left unset)."""
    m = vehicle_pb2.VehicleCommand(yaw_rate=yaw_rate, hold=hold, frame=frame)
    encode_header(m.header, t_ns, "world")
    if velocity is not None:
        encode_vector3(m.velocity, velocity)
    return m


# ---------------------------------------------------------------------------------- arm
def arm_command(t_ns: int, mode: int, values: ArrayLike = ()) -> arm_pb2.ArmCommand:
    """``arm/cmd`` in ``arm_base``: ``mode`` an ``ArmCommand.Mode`` (HOLD, STRAIN_RATE: q_dot,
    TENDON_DISPLACEMENT: m, TENDON_TENSION: N) and its ``values``."""
    m = arm_pb2.ArmCommand(mode=mode)
    encode_header(m.header, t_ns, "arm_base")
    m.values.extend(_floats(values))
    return m


def decode_arm_command(m: arm_pb2.ArmCommand, *, finite: bool = True) -> tuple[int, Array]:
    """``arm/cmd`` -> (its ``ArmCommand.Mode``, the values (n,) in that mode's unit)."""
    return int(m.mode), _values("ArmCommand.values", m.values, finite)


@dataclass(frozen=True)
class ArmReading:
    """``arm/state`` decoded: strains ``q`` and ``q_dot`` (basis units, per s), tendon
    lengths m (pull > 0), velocities m/s, tensions N, and the fault bits."""

    stamp_ns: int
    q: Array
    q_dot: Array
    tendon_length: Array
    tendon_velocity: Array
    tendon_tension: Array
    fault: int


def arm_state(t_ns: int, q: ArrayLike, q_dot: ArrayLike, tendon_length: ArrayLike,
              tendon_velocity: ArrayLike, tendon_tension: ArrayLike,
              fault: int = 0) -> arm_pb2.ArmState:
    """``arm/state`` in ``arm_base`` (units as :class:`ArmReading`)."""
    qv, qd = _floats(q), _floats(q_dot)
    if len(qv) != len(qd):
        raise ShapeError(f"arm state: expected q_dot like q ({len(qv)}), got {len(qd)}")
    m = arm_pb2.ArmState(fault=fault)
    encode_header(m.header, t_ns, "arm_base")
    m.q.extend(qv)
    m.q_dot.extend(qd)
    m.tendon_length.extend(_floats(tendon_length))
    m.tendon_velocity.extend(_floats(tendon_velocity))
    m.tendon_tension.extend(_floats(tendon_tension))
    return m


def decode_arm_state(m: arm_pb2.ArmState, *, finite: bool = True) -> ArmReading:
    """``arm/state`` -> :class:`ArmReading` (``ShapeError`` if q and q_dot differ in length)."""
    if len(m.q) != len(m.q_dot):
        raise ShapeError(f"arm state: expected q_dot like q ({len(m.q)}), got {len(m.q_dot)}")
    return ArmReading(m.header.stamp_ns, _values("ArmState.q", m.q, finite),
                      _values("ArmState.q_dot", m.q_dot, finite),
                      _values("ArmState.tendon_length", m.tendon_length, finite),
                      _values("ArmState.tendon_velocity", m.tendon_velocity, finite),
                      _values("ArmState.tendon_tension", m.tendon_tension, finite), int(m.fault))


# ---------------------------------------------------------------------------------- lines
@dataclass(frozen=True)
class LineSet:
    """``vision/lines`` decoded: the ids of the present lines and their ``(theta, rho)`` rows,
    (n, 2) rad and normalised image units, in ``camera``; their segments (n, 2, 2) px
    (distorted image, rows (x1, y1), (x2, y2)), scores (n,) in [0, 1], and how many reference
    lines there are."""

    stamp_ns: int
    ids: tuple[int, ...]
    s: Array
    segments_px: Array = field(default_factory=lambda: np.zeros((0, 2, 2)))
    scores: Array = field(default_factory=lambda: np.zeros(0))
    n_reference: int = 0

    @property
    def s_flat(self) -> Array:
        """The paper's feature vector ``s = [theta_1, rho_1, ...]`` (2n,)."""
        return self.s.reshape(-1)


def line_features(t_ns: int, ids: Sequence[int], s: ArrayLike, segments_px: ArrayLike,
                  scores: ArrayLike, *, frame_id: str = "camera", n_reference: int = 0,
                  backend: str = "", source_seq: int = 0,
                  latency_ns: int = 0) -> vision_pb2.LineFeatures:
    """``vision/lines``: line ``k`` is ``ids[k]`` with ``s[k] = (theta, rho)`` (rad, normalised
    units, in ``frame_id``), its segment ``segments_px[k]`` (2, 2) px and ``scores[k]``; the
    frame sensed at ``t_ns`` (``ShapeError`` if the rows do not agree)."""
    rows = np.asarray(s, dtype=np.float64).reshape(-1, 2).tolist()
    segs = np.asarray(segments_px, dtype=np.float64).reshape(-1, 4).tolist()
    sc = _floats(scores)
    if not len(ids) == len(rows) == len(segs) == len(sc):
        raise ShapeError(f"line features: expected as many ids, (theta, rho) rows, segments and "
                         f"scores, got {len(ids)}, {len(rows)}, {len(segs)}, {len(sc)}")
    m = vision_pb2.LineFeatures(n_reference=n_reference, backend=backend, source_seq=source_seq,
                                latency_ns=latency_ns)
    encode_header(m.header, t_ns, frame_id)
    for lid, (theta, rho), (x1, y1, x2, y2), score in zip(ids, rows, segs, sc, strict=True):
        ln = m.lines.add(id=int(lid), theta=theta, rho=rho, score=score)
        g = ln.segment
        g.x1, g.y1, g.x2, g.y2 = x1, y1, x2, y2
    return m


def decode_lines(m: vision_pb2.LineFeatures, *, finite: bool = True) -> LineSet:
    """``LineFeatures`` -> :class:`LineSet` (the backend and latency stay on the message; only
    ``(theta, rho)`` is checked finite: a NaN segment is drawn, never fed back)."""
    lines = m.lines
    s = np.array([(ln.theta, ln.rho) for ln in lines], dtype=np.float64).reshape(-1, 2)
    if finite and not np.isfinite(s).all():
        raise DecodeError(f"non-finite LineFeatures (theta, rho): {s.tolist()}")
    segs = np.array([(g.x1, g.y1, g.x2, g.y2) for g in (ln.segment for ln in lines)],
                    dtype=np.float64).reshape(-1, 2, 2)
    return LineSet(m.header.stamp_ns, tuple(int(ln.id) for ln in lines), s, segs,
                   np.array([ln.score for ln in lines], dtype=np.float64), int(m.n_reference))


# ---------------------------------------------------------------------------------- reference
def reference(t_ns: int, s_d: ArrayLike, s_d_dot: ArrayLike, f_dn: float, f_dn_dot: float,
              plane: ArrayLike = (), ids: Sequence[int] | None = None,
              frame_id: str = "camera") -> controller_pb2.Reference:
    """``controller/reference``: the desired features ``s_d`` (2n,) ``[theta_1, rho_1, ...]``
    (rad, normalised units, in the virtual camera) and their rates ``s_d_dot`` (per s), the
    desired normal force ``f_dn`` N and ``f_dn_dot`` N/s (``eq:error_main``), the target plane
    ``(a, b, c, d)`` in world (or empty), and the reference line ids (default: the pair
    index); ``s_d_dot`` empty: the rates are not given. ``ShapeError`` if ``s_d`` is odd or
    ``s_d_dot`` is neither like it nor empty, or the plane is not (4,) or empty."""
    sd, sdd, pl = _floats(s_d), _floats(s_d_dot), _floats(plane)
    if len(sd) % 2 or len(sdd) not in (0, len(sd)) or len(pl) not in (0, 4):
        raise ShapeError(f"reference: expected s_d of (theta, rho) pairs, s_d_dot like it and a "
                         f"(4,) or empty plane, got {len(sd)}, {len(sdd)}, {len(pl)}")
    m = controller_pb2.Reference(
        s_d=sd, s_d_dot=sdd, f_dn=float(f_dn), f_dn_dot=float(f_dn_dot), plane=pl,
        line_ids=range(len(sd) // 2) if ids is None else [int(i) for i in ids])
    encode_header(m.header, t_ns, frame_id)
    return m


def decode_reference(m: controller_pb2.Reference, *, finite: bool = True) -> ReferenceEvent:
    """``controller/reference`` -> the core's :class:`~tdacm.control.events.ReferenceEvent`
    (units as :func:`reference`; the ids as sent: a publisher may leave them out, see
    :func:`reference_line_ids`). ``DecodeError`` on a non-finite ``s_d``, ``s_d_dot``, force
    or plane unless ``finite=False``."""
    if finite and not (math.isfinite(m.f_dn) and math.isfinite(m.f_dn_dot)):
        raise DecodeError(f"non-finite Reference force: f_dn {m.f_dn}, f_dn_dot {m.f_dn_dot}")
    plane = _values("Reference.plane", m.plane, finite)
    return ReferenceEvent(m.header.stamp_ns, tuple(int(i) for i in m.line_ids),
                          _values("Reference.s_d", m.s_d, finite),
                          _values("Reference.s_d_dot", m.s_d_dot, finite), float(m.f_dn),
                          float(m.f_dn_dot), tuple(plane.tolist()))


def reference_line_ids(r: ReferenceEvent) -> tuple[int, ...] | None:
    """The ids of a decoded reference if there is one per ``(theta, rho)`` pair, else None
    (take the pairs in order)."""
    return r.ids if 2 * len(r.ids) == len(r.s_d) else None


# ---------------------------------------------------------------------------------- controller status
@dataclass(frozen=True)
class StatusVectors:
    """``controller/status``'s vectors: ``e_s = s_d - s`` (2n,) wrapped (``eq:error_main``),
    the disturbance estimate ``delta_s_hat`` (2n,) and ``q_dot_des`` ``[v_x, v_y, v_z,
    yaw_rate, q_dot...]`` (m/s, rad/s, strain rates); the scalars stay on the message."""

    stamp_ns: int
    e_s: Array
    delta_s_hat: Array
    q_dot_des: Array


def controller_status(t_ns: int, e_s: ArrayLike, delta_s_hat: ArrayLike, q_dot_des: ArrayLike,
                      frame_id: str = "camera", **scalars: Any) -> controller_pb2.ControllerStatus:
    """``controller/status`` (vectors as :class:`StatusVectors`); ``scalars`` are its other
    fields by name (mode, law, e_f, f_n, compute_ns, the input seqs, ...)."""
    m = controller_pb2.ControllerStatus(**scalars)
    encode_header(m.header, t_ns, frame_id)
    m.e_s.extend(_floats(e_s))
    m.delta_s_hat.extend(_floats(delta_s_hat))
    m.q_dot_des.extend(_floats(q_dot_des))
    return m


def decode_status_vectors(m: controller_pb2.ControllerStatus, *,
                          finite: bool = True) -> StatusVectors:
    """``controller/status`` -> :class:`StatusVectors`."""
    return StatusVectors(m.header.stamp_ns, _values("ControllerStatus.e_s", m.e_s, finite),
                         _values("ControllerStatus.delta_s_hat", m.delta_s_hat, finite),
                         _values("ControllerStatus.q_dot_des", m.q_dot_des, finite))


# ---------------------------------------------------------------------------------- the sim's outputs
def frame_transforms(t_ns: int, poses: Mapping[str, ArrayLike],
                     parent: str = "world") -> FrameTransforms:
    """``mocap/pose``: each child's (4, 4) pose in ``parent``, stamped ``t_ns``."""
    m = FrameTransforms()
    for child, T in poses.items():
        tf = m.transforms.add(parent_frame_id=parent, child_frame_id=child)
        encode_transform(tf, t_ns, *pose_parts(T))
    return m


def sim_vehicle_state(t_ns: int, obs: Observation) -> vehicle_pb2.VehicleState:
    """The sim's ``vehicle/state``: ``obs.T_w_uav`` and the body twist ``obs.V_uav``
    ([w; v] in ``uav``)."""
    p, q = pose_parts(obs.T_w_uav)
    tw = Twist.from_vector(obs.V_uav)
    return vehicle_state(t_ns, p, q, tw, obs.T_w_uav[:3, :3] @ tw.linear, mode="SIM",
                         armed=True, offboard=True, link_ok=True)


def sim_arm_state(t_ns: int, ps: PlantState) -> arm_pb2.ArmState:
    """The sim's ``arm/state``: the model's strains and the drive's pulls, rates, tensions."""
    return arm_state(t_ns, ps.model.q, ps.model.q_dot, ps.drive.pull, ps.drive.pull_rate,
                     ps.drive.tension, fault=ps.drive.errors)


def sim_truth(t_ns: int, ps: PlantState, obs: Observation, F_ft_true: Wrench,
              rtf: float) -> sim_pb2.SimTruth:
    """``sim/truth``: the full simulated state, in world (the wrench in ``ft``)."""
    m = sim_pb2.SimTruth(contact_depth=float(obs.p), normal_force=float(obs.f_n),
                         real_time_factor=float(rtf), step=ps.step)
    encode_header(m.header, t_ns, "world")
    encode_pose_matrix(m.uav, obs.T_w_uav)
    encode_twist(m.uav_twist, Twist.from_vector(obs.V_uav))
    m.q.extend(_floats(ps.model.q))
    m.q_dot.extend(_floats(ps.model.q_dot))
    encode_pose_matrix(m.tip, obs.T_w_tip)
    encode_pose_matrix(m.camera, obs.T_w_cam)
    for p in obs.backbone:
        encode_vector3(m.backbone.add(), p)
    encode_wrench(m.wrench_ft, F_ft_true)
    m.tendon_tension.extend(_floats(ps.drive.tension))
    m.tendon_displacement.extend(_floats(ps.drive.pull))
    return m


def decode_backbone(m: sim_pb2.SimTruth, *, finite: bool = True) -> Array:
    """``SimTruth.backbone`` -> (n, 3) points in world, m."""
    pts = [decode_vector3(b, finite=finite, what="SimTruth.backbone") for b in m.backbone]
    return np.array(pts, dtype=np.float64).reshape(-1, 3)


def clock(t_ns: int, rate: float) -> sim_pb2.Clock:
    """``clock``: the sim's time ``t_ns`` and its nominal real-time factor."""
    m = sim_pb2.Clock(rate=rate)
    encode_header(m.header, t_ns, "")
    return m


def image(t_ns: int, data: bytes, fmt: str, frame_id: str = "camera") -> CompressedImage:
    """``camera/image``: an encoded image (``fmt`` jpeg or png) sensed at ``t_ns``."""
    m = CompressedImage(frame_id=frame_id, data=data, format=fmt)
    encode_timestamp(m.timestamp, t_ns)
    return m


def decode_camera_matrix(m: CameraCalibration, *, finite: bool = True) -> Array:
    """``camera/info`` -> its ``K`` as a (3, 3) px matrix, as sent (``ShapeError`` if it does
    not hold 9 values; :func:`tdacm.camera.from_camera_info` reads the whole model)."""
    if len(m.K) != 9:
        raise ShapeError(f"CameraCalibration.K: expected 9 values, got {len(m.K)}")
    return _values("CameraCalibration.K", m.K, finite).reshape(3, 3)


def camera_info(t_ns: int, cam: CameraIntrinsics, frame_id: str = "camera") -> CameraCalibration:
    """``camera/info``: the intrinsics (:func:`tdacm.camera.to_camera_info`)."""
    from tdacm.camera import to_camera_info

    m = CameraCalibration(frame_id=frame_id, **to_camera_info(cam))
    encode_timestamp(m.timestamp, t_ns)
    return m


__all__ = [
    "ArmReading", "LineSet", "StatusVectors", "arm_command", "arm_state", "camera_info",
    "clock", "controller_status", "decode_arm_command", "decode_arm_state", "decode_backbone",
    "decode_camera_matrix", "decode_doubles", "decode_lines", "decode_reference",
    "decode_status_vectors", "frame_transforms", "image", "line_features", "reference",
    "reference_line_ids", "sim_arm_state", "sim_truth", "sim_vehicle_state", "vehicle_command",
    "vehicle_state", "wrench_stamped",
]
