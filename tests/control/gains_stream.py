"""A fixed, seeded stream of controller inputs and what a law commands on it: the check that
gains loaded from the tuned-gains files build the same controllers, output for output, as the
values that lived in code before (tests/control/data/tuned_outputs.npz, written from them).

Regenerate the reference only on purpose: ``python -m tests.control.gains_stream`` (it writes
what the current tuned files give)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tdacm.control.laws import ControlInputs, HybridController

REFERENCE = Path(__file__).parent / "data" / "tuned_outputs.npz"
STEPS = 200
FIELDS = ("q_dot_des", "V_cam_cmd", "Delta_hat_s", "u_s")
SCALARS = ("Delta_hat_f", "u_f", "r_f")


def stream(seed: int = 11, steps: int = STEPS) -> list[ControlInputs]:
    """Three lines, a random interaction matrix and J_t, an error that decays with noise, and a
    force that comes into contact after a quarter of the steps and follows f_dn with noise;
    the features are held for a stretch (vision_held) in the second half."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(6, 6))
    J_t = rng.normal(size=(6, 8))
    e0 = rng.normal(0.0, 0.05, 6)
    out = []
    for k in range(steps):
        t = 1e-3 * k
        contact = k >= steps // 4
        f_dn = 1.5 + 0.5 * np.sin(2.0 * t)
        f_n = f_dn + rng.normal(0.0, 0.2) if contact else 0.0
        out.append(ControlInputs(
            dt=1e-3, e_s=e0 * np.exp(-2.0 * t) + rng.normal(0.0, 2e-3, 6),
            s_d_dot=rng.normal(0.0, 1e-3, 6), L=L + rng.normal(0.0, 1e-3, (6, 6)), J_t=J_t,
            f_n=float(f_n), f_dn=float(f_dn), f_dn_dot=float(np.cos(2.0 * t)),
            line_ids=(0, 1, 2), vision_held=steps // 2 <= k < steps // 2 + 40))
    return out


def outputs(c: HybridController, inputs: list[ControlInputs]) -> dict[str, np.ndarray]:
    """Every step's command and estimates, stacked."""
    st = c.init_state()
    rows: dict[str, list[object]] = {k: [] for k in FIELDS + SCALARS}
    for inp in inputs:
        st, out = c.step(st, inp)
        for k in rows:
            rows[k].append(getattr(out, k))
    return {k: np.asarray(v, dtype=float) for k, v in rows.items()}


def _write() -> None:
    from tdacm.control.gains import CONTROLLERS, make_controller, packaged_gains_path, parse_gains_yaml

    data = {}
    for law in CONTROLLERS:
        g = parse_gains_yaml(packaged_gains_path(law, "ideal").read_text()).model()
        for k, v in outputs(make_controller(law, g, projection=True), stream()).items():
            data[f"{law}.{k}"] = v
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **data)


if __name__ == "__main__":
    _write()
