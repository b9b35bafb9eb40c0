"""The compliant-plant law option (tdacm.control.compliant): off, every law is bit for bit the
law as printed; on, its terms match independent computations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm import lines
from tdacm.control.compliant import CompliantParams, force_speed, split_rates
from tdacm.control.laws import (
    CFTSMC,
    CISMC,
    PDPI,
    CISMCGains,
    ControlInputs,
    HybridController,
    HybridParams,
    PDPIGains,
    compose,
)
from tdacm.control.linalg import DampingParams, damped_pinv
from tdacm.errors import ConfigError, ShapeError

# q_dot_des of four steps of each law, as computed by the laws before the option existed
# (commit 68b17a7, the same inputs()): the option off must reproduce them exactly.
GOLDEN: dict[str, list[list[float]]] = {
    'proposed_False': [
        [0.022231066635290734, 0.07149217659622065, 0.05280942469622024,
         0.05530061086274192, -0.12870600432297657, 0.01717298481911924],
        [-0.19159878766970484, -0.14502371949127812, -0.014259760705868957,
         0.04252026223764109, -0.12244424979404864, 0.1363962447073547],
        [0.25799329776730445, 0.1729632782542158, 0.07052222516577632,
         -0.011475512715586743, -0.00844073381452387, 0.10756781301637713],
        [0.10915206128833567, -0.016435692512250615, -0.0010700276923951146,
         -0.03777292248965644, 0.13261124821252634, -0.2622427222154375],
    ],
    'proposed_True': [
        [0.02984551881158122, 0.0740200323722569, 0.07852019379238567,
         0.09516608392039257, -0.18445310151808003, 0.0678275306315922],
        [-0.2105486964852492, -0.16613257136825232, -0.06890005910460117,
         -0.021895977576465032, -0.02104688412173028, 0.0069771019239886],
        [0.25033293509113913, 0.16316929244310305, 0.0496133388357229,
         -0.03259037979152172, 0.03185559557898923, 0.060447896894016764],
        [0.14412296359605492, 0.030867051512769892, 0.09288690756574049,
         0.05495410098778521, -0.040322720717959046, -0.04010476405175459],
    ],
    'pd_pi_False': [
        [0.026206988576324808, 0.022173372727194114, 0.03961901592884422,
         0.054015921302000065, -0.08401883820824807, 0.06583338432442667],
        [-1.3962432965479155, -1.447583070544456, -0.3587721888163502,
         0.1515530426021069, -0.24605745331039963, 1.1079448522871822],
        [2.141122620113018, 1.046634870297438, 0.3915871339462591,
         -0.11079265193569046, 0.43714885125510505, 1.249944390395967],
        [0.9060556701761199, -0.06246642540655417, 0.22290415778606382,
         -0.16730572644519365, 0.7676101191970599, -0.8935725681068784],
    ],
    'pd_pi_True': [
        [0.02753555334211537, 0.022614431392911312, 0.04410501454459536,
         0.06097162364929223, -0.09374555621944426, 0.07467155721401747],
        [-1.584492663991109, -1.6572794892434657, -0.9015717194415944,
         -0.48836119213697726, 0.7612291850591968, -0.17771155910537556],
        [2.025052090635178, 0.8982354841520055, 0.07477373884782446,
         -0.43072708650019353, 1.0477225912258414, 0.5359790281173764],
        [1.0518949573757053, 0.1348003883144827, 0.6147331230478337,
         0.2193941330292435, 0.04642292935866116, 0.03281020559158105],
    ],
    'cismc_False': [
        [0.0348223087894934, 0.044133485598883436, 0.07760594963031552,
         0.10536783970760184, -0.1708740363456856, 0.1152858186332967],
        [-0.07807520547071559, -0.047982345099262844, 0.02619735617532198,
         0.045934532169834896, -0.11530478701342906, 0.1334772531486092],
        [0.13592188297423102, 0.08656409019139957, 0.039016692661843363,
         -0.004804655308528061, -0.009388399201708749, 0.06355653890573695],
        [0.040112150069230856, -0.024755223342777067, -0.03278785568660216,
         -0.0410088852812498, 0.11621503333219638, -0.2015984782670624],
    ],
    'cismc_True': [
        [0.03811936693074604, 0.045228047265741665, 0.08873871382710583,
         0.12262959136832959, -0.19501253198567778, 0.13721923929125285],
        [-0.08930389560526227, -0.06049030802033814, -0.006179526771748049,
         0.00776495554834088, -0.055222197135221515, 0.05679047507815105],
        [0.1307909177503472, 0.0800040090667305, 0.025011772377396893,
         -0.01894754295673866, 0.01760236788189161, 0.03199528505957027],
        [0.060464487835444246, 0.0027739898069060976, 0.02189312637744145,
         0.01295631370796581, 0.015571060352746226, -0.07231880697169794],
    ],
}


def inputs(k: int) -> ControlInputs:
    rng = np.random.default_rng(7 + k)
    s = np.array([[0.1, 0.05], [1.7, -0.1], [-1.2, 0.2]]) + rng.normal(0, 0.01, (3, 2))
    e_s = rng.normal(0, 0.02, 6)
    L = lines.stack_interaction(s.ravel(), np.tile((0.0, 0.0, 3.0, -1.0), (3, 1)))
    J_t = np.random.default_rng(3).normal(0, 0.3, (6, 6)) + np.eye(6)
    return ControlInputs(dt=1e-3, e_s=e_s, s_d_dot=rng.normal(0, 0.01, 6), L=L, J_t=J_t,
                         f_n=0.8 + 0.1 * k, f_dn=1.0, f_dn_dot=0.0, line_ids=(0, 1, 2))


def laws(hp: HybridParams) -> dict[str, HybridController]:
    return {"proposed": CFTSMC(hp), "pd_pi": PDPI(hp, PDPIGains(K_d=0.3)),
            "cismc": CISMC(hp, CISMCGains())}


def hybrid(proj: bool, **kw: object) -> HybridParams:
    return HybridParams(n_lines_max=3, vision_projection=proj, k_e_hat=10.0,
                        damping=DampingParams(sigma_min=0.2, mu_max=0.2), **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("proj", [False, True])
def test_option_off_is_the_law_as_printed_bit_for_bit(proj: bool) -> None:
    for name, c in laws(hybrid(proj)).items():
        st = c.init_state()
        for k in range(4):
            st, o = c.step(st, inputs(k))
            assert [float(x) for x in o.q_dot_des] == GOLDEN[f"{name}_{proj}"][k], (name, k)
        # measured rates handed in change nothing without the option
        st2 = c.init_state()
        for k in range(4):
            st2, o2 = c.step(st2, replace(inputs(k), rates_meas=np.ones(6)))
            assert [float(x) for x in o2.q_dot_des] == GOLDEN[f"{name}_{proj}"][k]


def test_compliant_composition_against_an_independent_computation() -> None:
    """Vision through J_t^+, the force speed through the UAV translation columns only, the rate
    action subtracted: recomputed here from the printed formula's pieces."""
    opt = CompliantParams(rate_gains=(0.0, 0.0, 0.0, 1.5, 2.0, 2.0), approach_speed_max=0.004)
    rates = np.array([0.01, -0.02, 0.03, 0.2, -0.5, 0.7])
    for proj in (False, True):
        hp_off, hp_on = hybrid(proj), hybrid(proj, compliant=opt, contact_threshold=0.1)
        for name, c in laws(hp_on).items():
            inp = replace(inputs(2), rates_meas=rates)
            _, o = c.step(c.init_state(), inp)
            L_pinv, _ = damped_pinv(inp.L, hp_off.damping)
            J_pinv, _ = damped_pinv(inp.J_t, hp_off.damping)
            lam1 = o.lambda_1
            # the vision twist alone: the printed composition with the force channel zeroed
            V_vis = compose(hp_off, inp, o.u_s, 0.0, 0.0)[1]
            v_f = o.u_f / hp_off.k_e_hat + o.r_f
            V_f = L_pinv @ inp.L @ lam1 * v_f
            assert o.v_f == pytest.approx(v_f, abs=1e-15)
            J_f = inp.J_t[:, :3]
            v_uav = np.linalg.lstsq(J_f, V_f, rcond=None)[0]
            want = J_pinv @ V_vis
            want[:3] += v_uav
            want -= np.array(opt.rate_gains) * rates
            np.testing.assert_allclose(o.q_dot_des, want, rtol=1e-12, atol=1e-14, err_msg=name)
            np.testing.assert_allclose(o.V_cam_cmd, V_vis + V_f, rtol=1e-12, atol=1e-14)


def test_force_through_the_uav_moves_the_camera_as_asked() -> None:
    """J_f^+ V_f on the model's J_t (bent arm, tilted UAV) is the UAV world velocity that moves
    the camera at V_f's linear part: checked by moving the UAV and differencing the pose."""
    from tdacm.model import CoupledSystem, SimParams
    S = CoupledSystem(SimParams.preset("seed"))
    q = np.zeros(S.n_q)
    q[list(S.strain_coords(("bend_y", "bend_z")))] = (0.3, -0.4)
    st = S.initial_state(p_w_uav=(0.1, -0.7, 1.0), yaw=1.4, q=q, hover=False)
    T_w_cam, J = S.camera_jacobian(st)
    cols = [0, 1, 2, 3, *(4 + i for i in S.strain_coords(("bend_y", "bend_z")))]
    J_t = J[:, cols]
    V_f = np.array([0.0, 0.0, 0.0, 0.002, -0.001, 0.01])
    opt = CompliantParams()
    u = split_rates(opt, J_t, np.zeros((6, 6)).T, np.zeros(6), V_f, None)
    assert np.all(u[3:] == 0.0)
    h = 1e-3
    st2 = S.state_from(st, p_w_uav=np.asarray(st.p_w_uav) + h * u[:3])
    T2 = S.camera_jacobian(st2)[0]
    v_cam = T_w_cam[:3, :3].T @ (T2[:3, 3] - T_w_cam[:3, 3]) / h
    np.testing.assert_allclose(v_cam, V_f[3:], atol=1e-12)


def test_null_space_rate_action_damps_only_what_leaves_the_camera_still() -> None:
    """The projected rate action on the virtual camera's J_t (bent arm, tilted UAV, rank 4 of
    six controllable rates): the correction equals N N^T (g * u_meas) with N an orthonormal
    null-space basis from scipy's SVD, moves the camera by nothing, and a measured rate the
    camera sees through J_t alone (in J_t's row space) is not damped at all."""
    from scipy.linalg import null_space

    from tdacm.model import CoupledSystem, SimParams
    S = CoupledSystem(SimParams.preset("seed"))
    q = np.zeros(S.n_q)
    q[list(S.strain_coords(("bend_y", "bend_z")))] = (0.3, -0.4)
    st = S.initial_state(p_w_uav=(0.1, -0.7, 1.0), yaw=1.4, q=q, hover=False)
    T_w_cam, J = S.camera_jacobian(st)
    cols = [0, 1, 2, 3, *(4 + i for i in S.strain_coords(("bend_y", "bend_z")))]
    R_vc_cam = lines.virtual_camera_rotation(T_w_cam, S.pose(st, "uav")[:3, :3])
    J_t = lines.virtual_camera_jacobian(J[:, cols], R_vc_cam)
    J_pinv, rep = damped_pinv(J_t, DampingParams())
    assert not rep.damped
    N = null_space(J_t)
    assert N.shape == (6, 2)
    g = np.array([0.5, 0.5, 0.5, 1.5, 2.0, 2.0])
    rates = np.array([0.01, -0.02, 0.03, 0.2, -0.5, 0.7])
    zero = np.zeros(6)
    direct = CompliantParams(rate_gains=tuple(g))
    null = replace(direct, rate_null_space=True)
    d_direct = -split_rates(direct, J_t, J_pinv, zero, zero, rates)
    d_null = -split_rates(null, J_t, J_pinv, zero, zero, rates)
    np.testing.assert_allclose(d_direct, g * rates, rtol=1e-15)
    np.testing.assert_allclose(d_null, N @ N.T @ (g * rates), atol=1e-14)
    np.testing.assert_allclose(J_t @ d_null, 0.0, atol=1e-14)
    seen = J_t.T @ np.array([0.0, 0.0, 0.3, 0.01, -0.02, 0.05])  # in J_t's row space
    np.testing.assert_allclose(split_rates(null, J_t, J_pinv, zero, zero, seen / g), 0.0,
                               atol=1e-14)
    assert CompliantParams.for_uav_arm(2, 1.5, 2.0, uav_gain=0.5, null_space=True) == \
        replace(null, approach_speed_max=0.005)


def test_approach_cap() -> None:
    p = CompliantParams(approach_speed_max=0.005)
    assert force_speed(p, 0.3, 0.0, 0.1) == 0.005    # out of contact: closing capped
    assert force_speed(p, -0.3, 0.0, 0.1) == -0.3    # backing off is not
    assert force_speed(p, 0.3, 0.2, 0.1) == 0.3      # in contact: as asked


def test_rate_action_needs_the_measured_rates() -> None:
    opt = CompliantParams.for_uav_arm(2, yaw_gain=1.0, arm_gain=1.0)
    c = PDPI(hybrid(True, compliant=opt))
    with pytest.raises(ShapeError, match="measured rates"):
        c.step(c.init_state(), inputs(0))
    with pytest.raises(ConfigError):
        CompliantParams(approach_speed_max=0.0)
    with pytest.raises(ConfigError):
        CompliantParams(rate_gains=(0.0, -1.0))


def test_controller_service_sets_the_option_up_for_the_full_dynamics() -> None:
    from services.controller.service import ControllerSettings, build_core
    from tdacm.control.gains import full_gains
    from tdacm.experiments.compliant import TENDON_DAMPING

    plain = build_core(ControllerSettings(model_preset="seed_probe")).params
    assert plain.controller.params.compliant is None and plain.controller.params.k_e_hat == 1e4
    full = build_core(ControllerSettings(model_preset="seed_probe", plant_dynamics="full",
                                         approach_speed_max=0.004)).params
    hp = full.controller.params
    assert hp.compliant == CompliantParams.for_uav_arm(2, approach_speed_max=0.004)
    assert hp.k_e_hat == full_gains("proposed").k_e_hat and hp.damping == TENDON_DAMPING
    assert hp.contact_threshold == 0.1
    assert full.arm_index == list(full.system.strain_coords(("bend_y", "bend_z")))
    kept = build_core(ControllerSettings(model_preset="seed_probe", plant_dynamics="full",
                                         law="pd_pi", k_e_hat=20.0,
                                         gains={"pd_pi": {"K_if": 1.0}})).params.controller
    assert kept.params.k_e_hat == 20.0 and kept.gains.K_if == 1.0  # type: ignore[attr-defined]
    assert kept.gains.K_pf == full_gains("pd_pi").gains["K_pf"]  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="jacobian='model'"):
        build_core(ControllerSettings(jacobian="camera", plant_dynamics="full"))
