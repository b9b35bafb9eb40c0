# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); needs exploratory-options.patch applied.
import sys, numpy as np
from tdacm.actuators import ActuatedPlant, TendonDriveParams
from tdacm.model import CoupledSystem, SimParams
base = SimParams.preset("seed")
T_tip_cam = base.T_tip_cam.matrix()
probe = float(sys.argv[1]) if len(sys.argv) > 1 else 1/3 + 2.5e-4
pre = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
ct = T_tip_cam[:3, 3] + T_tip_cam[:3, :3] @ np.array([0.0, 0.0, probe])
p = base.updated(wall={"contact_offset": tuple(float(x) for x in ct), "k_e": 1e4})
S = CoupledSystem(p, fixed_base=True)
plant = ActuatedPlant(S, TendonDriveParams(preload=pre))
pen0 = float(S.observe(S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=np.pi / 2)).p)
for d in [0.5e-3, 1e-3, 2e-3, 4e-3, 8e-3, 16e-3]:
    ps = plant.initial(p_w_uav=(0.0, -pen0 + d, 0.0), yaw=np.pi / 2)
    # perturb: small bend
    ps = plant.command(ps, "strain_rate", np.array([0, 0.5, 0.5, 0.0]), 1e-3 * 0) if False else ps
    fs = []
    for k in range(1500):
        ps = plant.command(ps, "strain_rate", np.zeros(S.n_q), 1e-3)
        ps = plant.step(ps, np.zeros(3), 0.0, 1e-3)
        if k % 100 == 99: fs.append(float(S.observe(ps.model).f_n))
    print("d=%.2fmm f(t)=%s q=%s" % (d*1e3, np.round(fs, 2), np.round(ps.model.q, 3)))
