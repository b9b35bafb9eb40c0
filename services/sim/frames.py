"""The sim's ``tf/frames`` (services/runtime/tf.py): the transform tree of its truth.

Every edge comes from the model's world poses of the step (``Observation``: the same poses as
``sim/truth``), through :func:`tdacm.frames.tree_from_world`; all stamped with the step's time.
"""

from __future__ import annotations

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from services.runtime.tf import frame_transforms_msg
from tdacm.frames import tree_from_world
from tdacm.model.system import Observation


def frames_msg(t_ns: int, obs: Observation) -> FrameTransforms:
    """``tf/frames`` at sim time ``t_ns`` from the step's observation."""
    edges = tree_from_world(
        {
            "uav": obs.T_w_uav,
            "arm_base": obs.T_w_base,
            "tip": obs.T_w_tip,
            "camera": obs.T_w_cam,
            "ft": obs.T_w_ft,
        }
    )
    return frame_transforms_msg(edges, t_ns)
