"""Encoders of the sim's outputs: model observations -> wire messages (no numerics here)."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.timestamp_pb2 import Timestamp

from schemas import arm_pb2, common_pb2, force_pb2, sim_pb2, vehicle_pb2
from tdacm.actuators import PlantState
from tdacm.camera import CameraIntrinsics, to_camera_info
from tdacm.model.system import Observation
from tdacm.quat import R_to_quat


def stamp(ts: Timestamp, t_ns: int) -> None:
    ts.seconds, ts.nanos = divmod(int(t_ns), 1_000_000_000)


def vec3(v: common_pb2.Vector3, a: np.ndarray) -> None:
    v.x, v.y, v.z = float(a[0]), float(a[1]), float(a[2])


def pose(p: common_pb2.Pose, T: np.ndarray) -> None:
    vec3(p.position, T[:3, 3])
    q = R_to_quat(T[:3, :3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(c) for c in q)


def wrench(w: common_pb2.Wrench, F: np.ndarray) -> None:
    """F (6,) [m; f] (N m, N)."""
    vec3(w.angular, F[:3])
    vec3(w.linear, F[3:])


def wrench_msg(t_ns: int, F_ft: np.ndarray, step: int) -> force_pb2.WrenchStamped:
    m = force_pb2.WrenchStamped(status=0, device_seq=step)
    m.header.stamp_ns, m.header.frame_id = t_ns, "ft"
    wrench(m.wrench, F_ft)
    return m


def mocap_msg(t_ns: int, poses: dict[str, np.ndarray]) -> FrameTransforms:
    m = FrameTransforms()
    for child, T in poses.items():
        tf = m.transforms.add(parent_frame_id="world", child_frame_id=child)
        stamp(tf.timestamp, t_ns)
        tf.translation.x, tf.translation.y, tf.translation.z = (float(c) for c in T[:3, 3])
        q = R_to_quat(T[:3, :3])
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(c) for c in q)
    return m


def vehicle_state_msg(t_ns: int, obs: Observation) -> vehicle_pb2.VehicleState:
    m = vehicle_pb2.VehicleState(mode="SIM", armed=True, offboard=True, link_ok=True)
    m.header.stamp_ns, m.header.frame_id = t_ns, "world"
    pose(m.pose, obs.T_w_uav)
    vec3(m.twist.angular, obs.V_uav[:3])
    vec3(m.twist.linear, obs.V_uav[3:])
    vec3(m.velocity_world, obs.T_w_uav[:3, :3] @ obs.V_uav[3:])
    return m


def arm_state_msg(t_ns: int, ps: PlantState) -> arm_pb2.ArmState:
    m = arm_pb2.ArmState(fault=ps.drive.errors)
    m.header.stamp_ns, m.header.frame_id = t_ns, "arm_base"
    m.q.extend(float(x) for x in ps.model.q)
    m.q_dot.extend(float(x) for x in ps.model.q_dot)
    m.tendon_length.extend(float(x) for x in ps.drive.pull)
    m.tendon_velocity.extend(float(x) for x in ps.drive.pull_rate)
    m.tendon_tension.extend(float(x) for x in ps.drive.tension)
    return m


def truth_msg(t_ns: int, ps: PlantState, obs: Observation, F_ft_true: np.ndarray,
              rtf: float) -> sim_pb2.SimTruth:
    m = sim_pb2.SimTruth(contact_depth=float(obs.p), normal_force=float(obs.f_n),
                         real_time_factor=float(rtf), step=ps.step)
    m.header.stamp_ns, m.header.frame_id = t_ns, "world"
    pose(m.uav, obs.T_w_uav)
    vec3(m.uav_twist.angular, obs.V_uav[:3])
    vec3(m.uav_twist.linear, obs.V_uav[3:])
    m.q.extend(float(x) for x in ps.model.q)
    m.q_dot.extend(float(x) for x in ps.model.q_dot)
    pose(m.tip, obs.T_w_tip)
    pose(m.camera, obs.T_w_cam)
    for p in obs.backbone:
        vec3(m.backbone.add(), p)
    wrench(m.wrench_ft, F_ft_true)
    m.tendon_tension.extend(float(x) for x in ps.drive.tension)
    m.tendon_displacement.extend(float(x) for x in ps.drive.pull)
    return m


def clock_msg(t_ns: int, rate: float) -> sim_pb2.Clock:
    m = sim_pb2.Clock(rate=rate)
    m.header.stamp_ns, m.header.frame_id = t_ns, ""
    return m


def image_msg(t_ns: int, data: bytes, fmt: str) -> CompressedImage:
    m = CompressedImage(frame_id="camera", data=data, format=fmt)
    stamp(m.timestamp, t_ns)
    return m


def camera_info_msg(t_ns: int, cam: CameraIntrinsics) -> CameraCalibration:
    m = CameraCalibration(frame_id="camera", **to_camera_info(cam))
    stamp(m.timestamp, t_ns)
    return m
