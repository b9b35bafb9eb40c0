"""The tool axis and the force direction Q of the contact, from the model's frames.

One place for the geometry that the controller service (the law's Q, the core's f_n) and the
safety service (the supervisor's contact axis) both need, so that the two cannot disagree:

- the tool axis is the tip's x axis (the probe points along it);
- ``F_ft`` is the wall's wrench on the tool, so the push along the axis is ``-x_tip . f``;
- Q (1, 6) of eq:force_rate selects the contact point's velocity along the tool axis from the
  camera twist ``[w; v]``: ``Q = [r_c x n_c; n_c]`` with ``n_c`` the axis and ``r_c`` the
  contact point, both in the camera frame.

Pure: numbers from :class:`~tdacm.model.params.SimParams` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tdacm.model.params import SimParams

TOOL_AXIS_TIP = (1.0, 0.0, 0.0)
"""The tool axis in the tip frame: tip x."""
FORCE_SIGN = -1.0
"""f_n = FORCE_SIGN * axis . f: the F/T reads the wall's wrench on the tool, which pushes back."""


@dataclass(frozen=True)
class ToolAxis:
    """The tool axis of a model.

    ``axis_tip``: unit axis in ``tip``; ``force_sign``: f_n = force_sign * axis . f_tip (N);
    ``axis_ft``: ``n_ft`` with f_n = n_ft . f_ft (unit, ``ft``); ``Q_cam``: Q (6,) of
    eq:force_rate over the camera twist ``[w; v]`` (rad/s, m/s) in ``camera``, the angular
    part in m (the contact point's lever arm).
    """

    axis_tip: tuple[float, float, float]
    force_sign: float
    axis_ft: tuple[float, float, float]
    Q_cam: tuple[float, float, float, float, float, float]


def tool_axis(params: SimParams) -> ToolAxis:
    """The tool axis of ``params``' frames: ``T_tip_ft``, ``T_tip_cam`` and the contact point
    ``wall.contact_offset`` (m, tip), with Q of eq:force_rate (the paper's [0 0 0 0 0 1] when the
    axis is the camera's z and the contact point lies on it)."""
    axis = np.asarray(TOOL_AXIS_TIP)
    R_tip_ft = params.T_tip_ft.matrix()[:3, :3]
    n_ft = FORCE_SIGN * (R_tip_ft.T @ axis)
    T_tip_cam = params.T_tip_cam.matrix()
    R_ct = T_tip_cam[:3, :3].T
    n_c = R_ct @ axis
    r_c = R_ct @ (np.asarray(params.wall.contact_offset) - T_tip_cam[:3, 3])
    Q = (*np.cross(r_c, n_c), *n_c)
    return ToolAxis(axis_tip=TOOL_AXIS_TIP, force_sign=FORCE_SIGN,
                    axis_ft=(float(n_ft[0]), float(n_ft[1]), float(n_ft[2])),
                    Q_cam=tuple(float(x) for x in Q))  # type: ignore[arg-type]
