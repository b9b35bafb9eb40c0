# ruff: noqa
# Exploration script behind docs/full_dynamics.md (not part of the package); runs on the unpatched tree.
"""Static lateral buckling of the pushing chain (UAV yaw + constant-curvature bend_z + rigid
probe) against a frictionless wall, small angles, energy method:

    stiffness(F) = diag(k_R, K_b) - F H,   H = [[b + L + a, L^2/2 + a L], [., L^3/3 + a L^2]]

psi: UAV yaw about its CoM (its lateral translation is a free mode: the wall force is normal);
kappa: bend_z (1/m). k_R = w_yaw^2 J_z (N m/rad, the yaw loop's stiffness about a held yaw_ref),
K_b (N m^2 per 1/m... generalised) from the arm's own buckling load F_b (fixed base) measured by
buckle2.py: K_b = F_b H[1,1]. F_cr: the smallest F with det = 0."""
import numpy as np
from tdacm.model import SimParams

p = SimParams.preset("seed")
b = p.T_uav_base.xyz[0]
L = p.arm.length
T = p.T_tip_cam.matrix()
a = float((T[:3, 3] + T[:3, :3] @ np.array([0, 0, 1 / 3 + 2.5e-4]))[0])  # contact beyond the tip
H = np.array([[b + L + a, L**2 / 2 + a * L], [L**2 / 2 + a * L, L**3 / 3 + a * L**2]])
J_z = p.uav.inertia[2]
print(f"b={b} L={L} a={a:.4f} H={np.round(H, 4).tolist()}")
for F_b in (3.9,):
    K_b = F_b * H[1, 1]
    for w in (p.uav.inner_loop.yaw_bandwidth, 16.0, 1e3):
        k_R = w**2 * J_z
        Fs = np.linspace(0.01, 6, 60000)
        det = (k_R - Fs * H[0, 0]) * (K_b - Fs * H[1, 1]) - (Fs * H[0, 1]) ** 2
        F_cr = Fs[np.argmax(det <= 0)] if np.any(det <= 0) else np.inf
        print(f"arm alone F_b={F_b} N (K_b={K_b:.3f}); yaw bandwidth {w:g} rad/s (k_R={k_R:.2f} N m/rad,"
              f" alone {k_R / H[0, 0]:.2f} N): chain F_cr = {F_cr:.2f} N")
