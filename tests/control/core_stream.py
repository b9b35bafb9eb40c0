"""A recorded event stream through ControllerCore for the bit-identity test
(test_core_golden.py): 1.2 s of 1 kHz wrenches with vehicle and arm states at 100 Hz (and at
every wrench in one stretch), lines every 33 ms (ids dropping and re-ordered, a 0.2 s gap that
holds the vision), the reference changing, contact on and off, and a RETREAT, fed to every
law on the camera core and on the model core (strain and tendon inputs, paper and reference
plane, the delay compensation on). Every output field becomes bytes."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from tdacm import trajectories as trj
from tdacm.control import core as cc
from tdacm.experiments.scenarios import make_controller

MS = 1_000_000
LAWS = ("proposed", "pd_pi", "cismc")


def _quat_z(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def configurations() -> list[str]:
    """Names of the cores :func:`digest` runs."""
    out = []
    for law in LAWS:
        out.append(f"{law}/camera")
        for dyn in ("full-strains", "full-tendons", "kinematic"):
            for plane in ("paper", "reference"):
                out.append(f"{law}/{dyn}/{plane}")
    return out


def build(name: str) -> cc.ControllerCore:
    law, *rest = name.split("/")
    if rest == ["camera"]:
        return cc.ControllerCore(
            cc.CoreParams(controller=make_controller(law, projection=True), law=law, auto_start=True)
        )
    from services.controller.service import ControllerSettings, build_core

    dyn, plane = rest
    kw: dict[str, Any] = {"law": law, "model_preset": "seed_probe", "auto_start": True, "plane": plane}
    if dyn.startswith("full"):
        kw["plant_dynamics"] = "full"
        kw["arm_inputs"] = "tendons" if dyn == "full-tendons" else "strains"
    if plane == "reference":
        kw["delay_compensation_s"] = 0.04
    return build_core(ControllerSettings(**kw))


def _bytes(o: object) -> bytes:
    parts = []
    for k, v in vars(o).items():
        parts.append(k.encode())
        parts.append(np.asarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v).encode())
    return b"|".join(parts)


def run(core: cc.ControllerCore) -> list[bytes]:
    """Every output of the stream, as bytes."""
    model = core.params.jacobian == "model"
    n_q = core.params.system.n_q if model else 0  # type: ignore[union-attr]
    rng = np.random.default_rng(7)
    T = trj.camera_pose_facing([0.01, -1 / 3, 0.005])
    s = trj.project_target(T, trj.triangle_target()).reshape(-1, 2)
    sq = trj.square_reference(np.array([0.0]))
    ref = cc.ReferenceEvent(0, (0, 1, 2), sq.s_d[0], np.zeros(6), 0.5, 0.0, (0.0, 1.0, 0.0, -0.55))
    p0 = np.array([0.0, -0.86, 1.0]) if model else np.array([0.0, -1 / 3, 0.0])
    core.step(ref)
    outs: list[bytes] = []

    def feed(ev: cc.Event) -> None:
        outs.extend(_bytes(o) for o in core.step(ev))

    for k in range(1, 1200):
        t = k * MS
        every = 1 if 300 <= k < 360 else 10
        if k % every == 1 or every == 1:
            d = 1e-3 * rng.normal(size=3)
            feed(cc.VehicleEvent(t, p0 + d, _quat_z(np.pi / 2 + 0.2 * d[0])))
            if model:
                q = 1e-2 * rng.normal(size=n_q)
                feed(cc.ArmEvent(t, q, 0.1 * q))
        if k % 33 == 1 and not 500 <= k < 720:  # a gap: the vision is held past 150 ms
            ids = (0, 2) if k % 400 < 100 else ((2, 0, 1) if k % 400 < 200 else (0, 1, 2))
            rows = (s + 1e-3 * rng.normal(size=(3, 2)))[list(ids)]
            feed(cc.LinesEvent(max(0, t - 30 * MS), ids, rows))
        if k == 800:
            feed(
                cc.ReferenceEvent(
                    t, (0, 1, 2), sq.s_d[0] + 0.01, np.full(6, 1e-3), 1.0, 0.5, (0.0, 1.0, 0.0, -0.55)
                )
            )
        if k == 1000:
            feed(cc.SafetyEvent(t, 2, (0.0, 0.0, 0.0)))
        if k == 1050:
            feed(cc.SafetyEvent(t, 0))
            feed(cc.OperatorEvent(t, "RESET_SAFETY"))
        f = 0.8 + 0.9 * np.sin(k / 60)  # in and out of contact
        feed(
            cc.WrenchEvent(
                t,
                np.array([0.0, 0.0, 0.0, 0.0, 0.0, -f]) if model else np.array([0.0, 0.0, 0.0, 0.0, 0.0, f]),
            )
        )
    return outs


def digest(name: str) -> tuple[str, int]:
    """(sha256 of the outputs, their number) of one configuration."""
    outs = run(build(name))
    h = hashlib.sha256()
    for b in outs:
        h.update(b)
    return h.hexdigest(), len(outs)


def main() -> None:
    """``python -m tests.control.core_stream --write``: record data/core_golden.json from the
    code on the path (only from the reference code a change is to be judged against)."""
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--write", action="store_true", help="write data/core_golden.json")
    args = ap.parse_args()
    out = {name: list(digest(name)) for name in configurations()}
    if args.write:  # one set per numpy version (tests/control/test_core_golden.py)
        path = Path(__file__).parent / "data" / "core_golden.json"
        recorded = json.loads(path.read_text()) if path.exists() else {}
        recorded[f"numpy {np.__version__}"] = out
        path.write_text(json.dumps(recorded, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
