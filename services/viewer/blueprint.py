"""The Rerun blueprint that ``tdacm run viewer`` and ``tdacm view`` ship with (issue 20, item 5).

The viewer opens on the Test 1 layout rather than Rerun's automatic one. The views and the
entities they show (logged by `services.viewer.bridge`):

- **3D** (origin ``world``): the wall and its target, the UAV, the arm's backbone, the frames of
  ``tf/frames`` (``world/uav``, ``world/arm_base``, ``world/tip``, ``world/camera``,
  ``world/ft``, each with its axes) and the camera's frustum with the image in it;
- **Camera** (origin ``world/camera/image``): the image with the detected lines (green,
  ``detected``) and the desired ones drawn through K (red, ``desired``);
- **Normal force** (``plots/f_n``, ``plots/f_d``): f_n against its set-point f_dn (N);
- **||e_s||** (``plots/e_s_norm``): the feature error's norm, e_s = s_d - s (eq:error_main);
- **Health** (origin ``health``): one text log entry per change of a service's state or
  faults.

:data:`VIEWS` is that list as data; :func:`describe` is a screenshot-free description of the
layout (``tdacm view --blueprint`` prints it) and :func:`save` writes it as a ``.rbl`` file to
open beside any recording (``rerun run.rrd layout.rbl``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import rerun.blueprint as rrb


@dataclass(frozen=True)
class ViewSpec:
    """One view: its title, its Rerun view class, its origin and the entities it shows."""

    name: str
    kind: str  # the rerun.blueprint class name
    origin: str
    contents: tuple[str, ...] = ("$origin/**",)


VIEWS: tuple[ViewSpec, ...] = (
    ViewSpec("3D", "Spatial3DView", "world"),
    ViewSpec("Camera: detected and desired lines", "Spatial2DView", "world/camera/image"),
    ViewSpec("Normal force f_n and set-point f_d (N)", "TimeSeriesView", "plots", ("plots/f_n", "plots/f_d")),
    ViewSpec("||e_s||", "TimeSeriesView", "plots", ("plots/e_s_norm",)),
    ViewSpec("Health", "TextLogView", "health"),
)


def _view(v: ViewSpec) -> rrb.View:
    cls = getattr(rrb, v.kind)
    return cls(name=v.name, origin=v.origin, contents=list(v.contents))  # type: ignore[no-any-return]


def layout() -> rrb.Horizontal:
    """3D on the left; the camera over the force, ||e_s|| and health on the right."""
    three_d, camera, force, e_s, health = (_view(v) for v in VIEWS)
    return rrb.Horizontal(
        three_d,
        rrb.Vertical(camera, rrb.Horizontal(force, e_s), health, row_shares=[3, 2, 1]),
        column_shares=[1, 1],
    )


def blueprint(*parts: rrb.BlueprintPart) -> rrb.Blueprint:
    """The shipped blueprint: :func:`layout`, panels collapsed, plus ``parts`` (a time panel)."""
    return rrb.Blueprint(layout(), *parts, collapse_panels=True)


def describe() -> list[dict[str, object]]:
    """The views as plain data: name, view class, origin and contents."""
    return [{"name": v.name, "kind": v.kind, "origin": v.origin, "contents": list(v.contents)} for v in VIEWS]


def save(path: Path, application_id: str) -> None:
    """Write the blueprint as a ``.rbl`` file for ``application_id``'s recordings."""
    blueprint().save(application_id, str(path))
