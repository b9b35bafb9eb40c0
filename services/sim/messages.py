"""The sim's encoders under the names services/sim/service.py calls: thin aliases of
:mod:`schemas.codec`, where the conversions live and are tested."""

from __future__ import annotations

import numpy as np

from schemas import codec, force_pb2, sim_pb2
from tdacm.actuators import PlantState
from tdacm.model.system import Observation

image_msg = codec.image
camera_info_msg = codec.camera_info
clock_msg = codec.clock
mocap_msg = codec.frame_transforms
vehicle_state_msg = codec.sim_vehicle_state
arm_state_msg = codec.sim_arm_state


def wrench_msg(t_ns: int, F_ft: np.ndarray, step: int) -> force_pb2.WrenchStamped:
    """``F_ft`` (6,) [m; f] (N m, N) in ``ft``; ``step`` is the device sequence number."""
    return codec.wrench_stamped(t_ns, codec.Wrench.from_vector(F_ft), "ft", device_seq=step)


def truth_msg(t_ns: int, ps: PlantState, obs: Observation, F_ft_true: np.ndarray,
              rtf: float) -> sim_pb2.SimTruth:
    """``F_ft_true`` (6,) [m; f] in ``ft``."""
    return codec.sim_truth(t_ns, ps, obs, codec.Wrench.from_vector(F_ft_true), rtf)
