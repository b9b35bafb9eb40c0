"""The UAV pushing on the wall through its velocity loop (tdacm.model, full dynamics).

In stiff contact the UAV cannot follow a velocity set-point into the wall. It stops against the
wall, the velocity error stays the set-point, and the loop's integrator winds up at v_cmd: the
thrust tilts further and the push grows, about m_est k_i v_cmd N/s (k_i = 1 1/s^2 here), plus
what the contact's moment adds through the attitude loop. A force law that commands velocities
(the paper's, with k_e_hat = 1e4 N/m) therefore meets a plant of a few N/m on the full
dynamics, not the wall's k_e (docs/control.md 12). Checked here against the momentum balance:
at rest the wall's push on the probe is what the tilted thrust gives along the wall normal.
"""

from __future__ import annotations

import numpy as np

from tdacm.actuators import ActuatedPlant
from tdacm.model import CoupledSystem, SimParams
from tdacm.quat import quat_to_R


def test_a_velocity_set_point_into_the_wall_winds_the_loop_up_into_a_push() -> None:
    base = SimParams.preset("seed")
    T_tip_cam = base.T_tip_cam.matrix()
    probe = T_tip_cam[:3, 3] + T_tip_cam[:3, :3] @ np.array([0.0, 0.0, 0.05])
    p = base.updated(wall={"contact_offset": tuple(float(x) for x in probe), "k_e": 1e4})
    S = CoupledSystem(p)
    plant = ActuatedPlant(S)
    pen = float(S.observe(S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=np.pi / 2)).p)
    ps = plant.initial(p_w_uav=(0.0, -pen - 1e-4, 0.0), yaw=np.pi / 2)  # 0.1 mm off the wall
    v = 0.02  # m/s into the wall (world +y; the wall normal is -y)
    dt, n = 1e-3, 4000
    f, thrust_y, v_y, v_int = (np.zeros(n) for _ in range(4))
    for k in range(n):
        ps = plant.command(ps, "hold", np.zeros(0), dt)
        ps = plant.step(ps, np.array([0.0, v, 0.0]), 0.0, dt)
        m = ps.model
        R = quat_to_R(m.quat_w_uav)
        f[k] = float(S.observe(m, plant.inputs(ps)).f_n)
        thrust_y[k] = m.thrust_torque[0] * R[1, 2]  # N, the thrust along the wall normal
        v_y[k] = (R @ m.eta_uav[3:])[1]
        v_int[k] = m.v_int[1]
    t = dt * np.arange(1, n + 1)
    t_c = t[np.argmax(f > 0.0)]
    late = t > 2.0
    assert t_c < 0.1
    assert abs(np.mean(v_y[late])) < 0.05 * v  # stopped by the wall
    assert np.isclose(v_int[-1], v * (t[-1] - t_c), rtol=0.1)  # the integrator winds at v_cmd
    assert np.isclose(np.mean(f[late]), np.mean(thrust_y[late]), rtol=0.1)  # momentum balance
    # the push: at least what the loop asks for, m_est (k_v v + k_i v_int), and at most twice
    # that (the contact's moment tilts the UAV further); 0.5 N after 4 s where a law that
    # takes the wall's k_e expects k_e v = 200 N/s
    il = p.uav.inner_loop
    m_est = p.uav.mass + p.arm.mass
    last = t > 3.0
    asked = m_est * (il.vel_bandwidth * v + il.vel_integral * np.mean(v_int[last]))
    assert asked < np.mean(f[last]) < 2.0 * asked, (np.mean(f[last]), asked)
