# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
"""Fixed-base arm (UAV clamped level), tendon drive in STRAIN_RATE with zero rates (q_ref = 0),
probe of Test 1 pressed into the frictionless wall by d mm; bend_z (lateral) perturbed by a
0.05 1/m kick of q_ref for 0.1 s at the start, then q_ref held. Prints the force and the
strains after 2 s: the lateral strain runs away beyond the arm's own buckling load."""
import sys, numpy as np
from tdacm.actuators import ActuatedPlant, TendonDriveParams
from tdacm.model import CoupledSystem, SimParams
pre = float(sys.argv[1]) if len(sys.argv) > 1 else 6.0
base = SimParams.preset("seed")
T = base.T_tip_cam.matrix()
ct = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, 1/3 + 2.5e-4])
p = base.updated(wall={"contact_offset": tuple(float(x) for x in ct), "k_e": 1e4})
S = CoupledSystem(p, fixed_base=True)
iz = S.strain_coords(("bend_z",))[0]
plant = ActuatedPlant(S, TendonDriveParams(preload=pre))
pen0 = float(S.observe(S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=np.pi / 2)).p)
for d in [1e-3, 2e-3, 4e-3, 8e-3, 12e-3]:
    ps = plant.initial(p_w_uav=(0.0, -pen0 + d, 0.0), yaw=np.pi / 2)
    for k in range(2000):
        r = np.zeros(S.n_q)
        if k < 100: r[iz] = 0.5
        ps = plant.command(ps, "strain_rate", r, 1e-3)
        ps = plant.step(ps, np.zeros(3), 0.0, 1e-3)
    print("preload %.1f d=%4.1f mm  f=%.3f N  q=%s" % (pre, d * 1e3, float(S.observe(ps.model).f_n), np.round(ps.model.q, 3)), flush=True)
