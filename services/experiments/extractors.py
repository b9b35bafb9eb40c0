"""``tdacm experiment extractors``: Test 3 with ideal features and with rendered images through
the line extractors (lsd, learned, apriltag) at 30 Hz, same controller and gains."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from services.experiments.run import _row, _write, load_gains
from tdacm import lines
from tdacm import trajectories as trj
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import FeatureSource, reference_for, run


def _feature_source(backend: str, s_d0: np.ndarray, T_w_cam_d0: np.ndarray) -> FeatureSource:
    """Render the paper's target and run the backend's pipeline; ids are our line order."""
    from tdacm.camera import CameraIntrinsics
    from tdacm.render import render
    from tdacm.scene import SceneParams, build_scene
    from tdacm.vision.pipeline import LinePipeline

    scene = build_scene(SceneParams(triangle_center=(0.0, 0.0), extent_m=(-0.6, 0.6, -0.6, 0.6),
                                    tags=backend == "apriltag",
                                    triangle_style="none" if backend == "apriltag" else "filled"))
    cam = CameraIntrinsics()
    pipe = LinePipeline(backend, cam)
    img0 = render(scene, cam, T_w_cam_d0)
    n = s_d0.size // 2
    if backend in ("learned", "apriltag"):
        ref = pipe.set_reference_image(img0)
        # map the pipeline's reference ids to our line order by nearest (theta, rho)
        mapping: dict[int, int] = {}
        for rid, row in zip(ref.ids, ref.lines, strict=True):
            al = lines.align_to_reference(np.tile(row, n), s_d0)
            d = np.sum(lines.feature_error(s_d0, al).reshape(-1, 2) ** 2, axis=1)
            mapping[int(rid)] = int(np.argmin(d))
    else:
        pipe.set_reference_features(s_d0, ids=np.arange(n))
        mapping = {i: i for i in range(n)}

    def features(T_w_cam: np.ndarray, t: float) -> tuple[np.ndarray, tuple[int, ...]]:
        m = pipe.process(render(scene, cam, T_w_cam)).matched
        s = np.full(2 * n, np.nan)
        ids = []
        for i, row in zip(m.ids, m.lines, strict=True):
            j = mapping.get(int(i))
            if j is not None and j not in ids:
                s[2 * j: 2 * j + 2] = row
                ids.append(j)
        return s, tuple(sorted(ids))

    return features


def experiment_extractors(out: Path, extractors: list[str], duration: float = 5.0,
                          figures: bool = True, gains_file: Path | None = None,
                          law: str = "proposed") -> dict[str, Any]:
    gains, source = load_gains(gains_file)
    base = replace(scn.test3(), duration=duration, feature_rate=30.0)
    ref = reference_for(base)
    res: dict[str, Any] = {}
    traces = {}
    for name in extractors:
        c = scn.make_controller(law, gains[law], projection=True)
        try:
            feats = None if name == "ideal" else _feature_source(name, ref.s_d[0],
                                                                 ref.T_w_cam_d[0])
            tr = run(c, base, ref, features=feats)
        except Exception as exc:  # a backend that cannot run here (e.g. no weights) is reported
            res[name] = {"available": False, "error": f"{type(exc).__name__}: {exc}"}
            continue
        traces[name] = tr
        res[name] = {"available": True, **_row(scn.summarize(tr)),
                     "lines_seen_mean": float(np.mean(tr.n_lines))}
    files = {}
    if figures and traces:
        from services.experiments.figures import all_figures

        files["figures"] = all_figures(traces, out, "extractors")
    summary = {k: ({"vision_rmse_time": v["vision"]["time"]["RMSE"],
                    "force_rmse_time_N": v["force"]["time"]["RMSE"],
                    "lines_seen_mean": v["lines_seen_mean"], "diverged": v["diverged"]}
                   if v.get("available") else v) for k, v in res.items()}
    payload = {"experiment": "extractors", "law": law, "gains": gains[law],
               "gains_source": source, "duration_s": duration, "feature_rate_hz": 30.0,
               "results": res, "summary": summary, "files": files}
    _write(out, payload)
    return payload


__all__ = ["experiment_extractors", "trj"]
