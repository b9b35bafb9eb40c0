"""Stepped states of the coupled model and of the actuated plant, as bytes, for the bit-identity
test of the step path (test_step_golden.py): every configuration steps from a fixed state under
fixed commands, and every step's state (all arrays and scalars, drive included) goes into one
sha256. Contact on the tip and on the backbone, friction, every arm mode, a tip wrench, the
fixed base and the free UAV, three bases; the plant through hold, strain rate, displacement and
tension.

    python -m tests.model.step_stream [--write]   # print (or record) the digests
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tdacm.actuators import ActuatedPlant, PlantState
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem, Inputs, State

GOLDEN = Path(__file__).parent / "data" / "step_golden.json"
N = 300
DT = 1e-3


def env_key() -> str:
    """The recorded set's key: numba compiles the kernels, numpy's BLAS runs their products."""
    import numba

    return f"numpy {np.__version__}, numba {numba.__version__}"


def _state_bytes(s: State) -> bytes:
    return b"".join(np.asarray(getattr(s, f)).tobytes() for f in (
        "p_w_uav", "quat_w_uav", "eta_uav", "q", "q_dot", "thrust_torque", "v_int")) \
        + repr((s.yaw_ref, s.t_ns)).encode()


def _plant_bytes(ps: PlantState) -> bytes:
    d = ps.drive
    axes = repr([(a.pos, a.vel, a.vel_integrator, a.torque_target, a.torque_estimate, int(a.error))
                 for a in d.axes]).encode()
    return _state_bytes(ps.model) + axes + b"".join(np.asarray(x).tobytes() for x in (
        d.setpoint, d.q_ref, d.pull_offset, d.tension, d.elongation, ps.l_q, ps.l_q_dot))


def _model(params: SimParams, inputs: Inputs, n: int = N, q0: object | None = None,
           gap: float = 5e-5, backbone: bool = False, **kw: bool) -> Callable[[], bytes]:
    def run() -> bytes:
        S = CoupledSystem(params, **kw)
        s = S.initial_state(q=q0)
        o = S.observe(s)
        # the signed depth in the wall y = 0 (< 0: a gap) of the contact point, or of the
        # deepest backbone node
        y = float(o.backbone[:, 1].max()) if backbone else o.p
        y = y if np.isfinite(y) else -1.0
        s = S.initial_state(p_w_uav=(0.0, -0.75 - y + gap, 1.0), q=q0)
        h = hashlib.sha256()
        for _ in range(n):
            s = S.step(s, inputs, DT)
            h.update(_state_bytes(s))
        o = S.observe(s, inputs)
        h.update(o.F_ft.tobytes() + o.tendon_tensions.tobytes() + repr(o.f_n).encode())
        return h.digest()
    return run


def _plant(schedule: list[tuple[str, object]], basis: str = "preset") -> Callable[[], bytes]:
    def run() -> bytes:
        p = SimParams.preset("seed_probe")
        S = CoupledSystem(p if basis == "preset" else p.with_basis(basis))
        pl = ActuatedPlant(S)
        s0 = pl.initial(p_w_uav=(0.0, 0.0, 1.0), yaw=np.pi / 2)
        gap = S.observe(s0.model).p
        ps = pl.initial(p_w_uav=(0.0, -gap + 5e-5, 1.0), yaw=np.pi / 2)
        v = np.array([0.05, 0.005, 0.0])
        h = hashlib.sha256()
        per = N // len(schedule)
        for mode, values in schedule:
            for k in range(per):
                vals = np.asarray(values, dtype=float) * (1.0 + 0.01 * k)
                ps = pl.step(pl.command(ps, mode, vals, DT), v, 0.02, DT)  # type: ignore[arg-type]
                h.update(_plant_bytes(ps))
        return h.digest()
    return run


def _configs() -> dict[str, Callable[[], bytes]]:
    seed, probe = SimParams.preset("seed"), SimParams.preset("seed_probe")
    slide = Inputs(v_w_cmd=np.array([0.05, 0.005, 0.0]))
    disp = Inputs(v_w_cmd=np.array([0.02, 0.01, -0.01]), yaw_rate_cmd=0.1,
                  arm_mode="displacement", arm_values=np.array([0.002, 0.0, -0.001, 0.0005]),
                  W_tip_w=np.array([0.001, -0.002, 0.0, 0.1, 0.0, -0.2]))
    tens = Inputs(v_w_cmd=np.array([0.0, 0.01, 0.0]), arm_values=np.array([2.0, 0.5, 0.0, 1.0]))
    fric = seed.updated(wall={"mu": 0.3, "c_e": 5.0})
    bent = np.zeros(4)
    bent[2] = 8.0  # bend_z past a half turn: the middle of the backbone leads, into the wall
    return {
        "constant/slide": _model(seed.with_basis("constant"), slide),
        "quadratic/slide": _model(seed.with_basis("quadratic"), slide),
        "sections2/friction": _model(fric.with_basis("sections2"), slide),
        "probe/displacement": _model(probe, disp),
        "probe/tension": _model(probe, tens),
        "seed/backbone": _model(seed, tens, q0=bent, gap=2e-4, backbone=True),
        "seed/fixed_base": _model(seed, tens, fixed_base=True),
        "seed/free": _model(seed.updated(wall={"enabled": False}), tens, n=100,
                            uav_control=False),
        "plant/strain_rate": _plant([("strain_rate", [0.0, 0.5, -0.3, 0.0])]),
        "plant/modes": _plant([("hold", [0.0] * 4), ("strain_rate", [0.1, 0.2, 0.3, 0.0]),
                               ("displacement", [0.001, 0.0, 0.002, 0.0]),
                               ("tension", [1.0, 2.0, 0.0, 0.5])]),
        "plant/quadratic": _plant([("strain_rate", [0.01 * i for i in range(12)])],
                                  basis="quadratic"),
    }


def configurations() -> list[str]:
    return list(_configs())


def digest(name: str) -> str:
    return _configs()[name]().hex()


def main(argv: list[str]) -> int:
    out = {name: digest(name) for name in configurations()}
    if "--write" in argv:
        rec = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        rec[env_key()] = out
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    print(json.dumps({env_key(): out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
