"""The coupled UAV + continuum-arm + wall model: one system, base coordinates first.

Generalized velocity nu = [eta_u; q_dot]: eta_u (6,) the UAV body twist [w; v] in `uav` (FLU),
q_dot (n_q,) strain-coordinate rates. The UAV pose is a position and a unit quaternion (never
singular); the arm strain xi(X) = xi* + B(X) q (GVS, Renda et al. 2018). Paper eq:main_strain,
eq:twist_SE3, eq:jacobian_general.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tdacm import se3
from tdacm.errors import ConfigError, NumericalError, ShapeError
from tdacm.model import _kernels as kn
from tdacm.model import _lie_kernels as lk
from tdacm.model import _step_kernels as sk
from tdacm.model import basis as bs
from tdacm.model.params import STRAIN_NAMES, SimParams
from tdacm.model.state import Inputs, Observation, State, Terms
from tdacm.quat import R_to_quat, quat_to_R, yaw_quat

Array = NDArray[np.float64]
FRAMES = ("uav", "arm_base", "tip", "camera", "ft", "contact")


def _ro(a: Array) -> Array:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _pack(s: State) -> Array:
    """The packed state of :mod:`tdacm.model._step_kernels` (read-only, as the kernel's own)."""
    x = np.concatenate((s.p_w_uav, s.quat_w_uav, s.eta_uav, s.q, s.q_dot, s.thrust_torque,
                        s.v_int, (s.yaw_ref,)), dtype=np.float64)
    if x.shape != (21 + 2 * s.q.shape[0],):
        shapes = [getattr(s, f).shape for f in ("p_w_uav", "quat_w_uav", "eta_uav",
                                                "thrust_torque", "v_int")]
        raise ShapeError(f"expected p, quat, eta, thrust_torque, v_int of (3,), (4,), (6,), "
                         f"(4,), (3,), got {shapes}")
    x.setflags(write=False)
    return x


def _vec(x: object, n: int, name: str) -> Array:
    a = np.array(x, dtype=np.float64)
    if a.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), got {a.shape}")
    if not math.isfinite(float(a.sum())):
        raise ShapeError(f"{name}: expected finite values, got {a}")
    return a


class CoupledSystem:
    """UAV (rigid body + inner loop) carrying the GVS arm, with a penalty wall.

    fixed_base=True clamps the UAV (arm-only studies, statics); uav_control=False leaves the UAV
    free with no thrust (energy tests).
    """

    def __init__(self, params: SimParams, *, fixed_base: bool = False,
                 uav_control: bool = True) -> None:
        self.params = params
        self.fixed_base = fixed_base
        self.uav_control = uav_control and not fixed_base
        arm = params.arm
        self.disc = bs.discretise(arm)
        self.n_q = self.disc.n_a
        self.nv = 6 + self.n_q
        self.labels = self.disc.labels
        self._K = bs.generalized_matrix(self.disc, bs.stiffness_diag(arm))
        self._D = bs.generalized_matrix(self.disc, bs.damping_diag(arm))
        self._Ma = bs.inertia_diag(arm)
        self._Mp = np.array([*arm.tip_inertia, arm.tip_mass, arm.tip_mass, arm.tip_mass])
        u = params.uav
        self._Mu = np.array([*u.inertia, u.mass, u.mass, u.mass])
        self._td = bs.tendon_offsets(arm)
        self._g_us = params.T_uav_base.matrix()
        self._g_tc = params.T_tip_cam.matrix()
        self._Ad_ct = se3.Ad_inv(self._g_tc)  # tip twist -> camera twist (camera_jacobian)
        self._g_tf = params.T_tip_ft.matrix()
        self._grav = np.asarray(params.gravity, dtype=float)
        wl = params.wall
        self._wall = np.array([1.0 if wl.enabled else 0.0, wl.k_e, wl.c_e, wl.mu, wl.v_slip,
                               1.0 if wl.backbone_contact else 0.0])
        self._wall_o = np.asarray(wl.point, dtype=float)
        self._wall_n = np.asarray(wl.normal, dtype=float)
        self._r_c = np.asarray(wl.contact_offset, dtype=float)
        il = u.inner_loop
        m_est = il.mass_estimate if il.mass_estimate is not None else u.mass + arm.mass
        self._ilp = np.array([m_est, il.vel_bandwidth, il.vel_integral, il.att_bandwidth,
                              il.att_damping, il.yaw_bandwidth, il.max_tilt, il.thrust_min,
                              il.thrust_max, *il.torque_max, il.motor_time_constant,
                              il.max_speed, il.max_yaw_rate])
        self._l0, _ = kn.tendon_terms(np.zeros(self.n_q), bs.XI_STAR, self.disc.Bn,
                                      self.disc.w, self._td)
        self._m_total = u.mass + arm.mass
        # Inputs are frozen: the conversion of the last one is reused while it is passed again
        self._last_inputs: tuple[object, tuple] = (None, ())
        # the step kernel's constants, in its order, in one read-only vector (unpack_consts)
        parts = [np.ravel(np.asarray(a, dtype=np.float64)) for a in (
            self._ilp, self._g_us, bs.XI_STAR, self.disc.H, self.disc.BZ, self.disc.Bn,
            self.disc.w, self._Ma, self._Mp, self._Mu, self._K, self._D, self._td,
            arm.tendon_stiffness, self._l0, self._grav, self._r_c, self._wall_o,
            self._wall_n, self._wall)]
        self._consts = (_ro(np.concatenate(parts)),
                        np.cumsum([0] + [a.size for a in parts]).astype(np.int64),
                        np.array([self.n_q, self.disc.H.shape[0], self._td.shape[0],
                                  self.disc.Bn.shape[0]], dtype=np.int64))
        # (the last state step returned, its packed vector): the next step starts from it
        self._last_packed: tuple[object, Array] = (None, np.zeros(0))

    # ----------------------------------------------------------------- state
    @property
    def K(self) -> Array:
        """Generalized stiffness int B^T Sigma B dX (n_q, n_q)."""
        return self._K.copy()

    @property
    def D(self) -> Array:
        """Kelvin-Voigt damping int B^T Upsilon B dX (n_q, n_q)."""
        return self._D.copy()

    def initial_state(self, p_w_uav: object = (0.0, -0.75, 1.0), yaw: float = math.pi / 2,
                      q: object | None = None, quat_w_uav: object | None = None,
                      hover: bool = True, t_ns: int = 0) -> State:
        """A state at rest. By default the UAV hovers (thrust = total weight) facing +y, i.e.
        with the straight arm pointing at the default wall (plane y = 0)."""
        qv = np.zeros(self.n_q) if q is None else _vec(q, self.n_q, "q")
        quat = yaw_quat(yaw) if quat_w_uav is None else _vec(quat_w_uav, 4, "quat_w_uav")
        quat = quat / np.linalg.norm(quat)
        tt = np.zeros(4)
        if hover and self.uav_control:
            tt[0] = self._m_total * float(np.linalg.norm(self._grav))
        yaw0 = se3.yaw_of(quat_to_R(quat))
        return State(p_w_uav=_ro(_vec(p_w_uav, 3, "p_w_uav")), quat_w_uav=_ro(quat),
                     eta_uav=_ro(np.zeros(6)), q=_ro(qv), q_dot=_ro(np.zeros(self.n_q)),
                     thrust_torque=_ro(tt), v_int=_ro(np.zeros(3)), yaw_ref=yaw0, t_ns=t_ns)

    def state_from(self, state: State, **changes: object) -> State:
        """A copy of state with fields replaced (arrays validated and frozen)."""
        conv: dict[str, Any] = {
            k: (_ro(np.asarray(v, dtype=float)) if k not in ("yaw_ref", "t_ns") else v)
            for k, v in changes.items()}
        return replace(state, **conv)

    def _check(self, s: State) -> None:
        if s.q.shape != (self.n_q,) or s.q_dot.shape != (self.n_q,):
            raise ShapeError(f"expected q, q_dot of shape ({self.n_q},), got {s.q.shape}, "
                             f"{s.q_dot.shape}")

    # ------------------------------------------------------------ kinematics
    def _pass(self, s: State, with_jdot: bool) -> tuple[Array, ...]:
        self._check(s)
        g_w_u = kn.pose_matrix(np.array(s.p_w_uav), np.array(s.quat_w_uav))
        eta = np.zeros(6) if self.fixed_base else np.array(s.eta_uav)
        return (g_w_u, *kn.arm_pass(g_w_u, eta, np.array(s.q), np.array(s.q_dot), self._g_us,
                                    bs.XI_STAR, self.disc.H, self.disc.BZ, with_jdot))

    def _frame_offset(self, frame: str) -> tuple[int, Array]:
        """(node index, transform from that node) of a named frame."""
        if frame == "arm_base":
            return 0, np.eye(4)
        if frame == "tip":
            return -1, np.eye(4)
        if frame == "camera":
            return -1, self._g_tc
        if frame == "ft":
            return -1, self._g_tf
        if frame == "contact":
            g = np.eye(4)
            g[:3, 3] = self._r_c
            return -1, g
        raise ShapeError(f"expected a frame in {FRAMES}, got {frame!r}")

    def pose(self, state: State, frame: str = "tip") -> Array:
        """T_w_<frame> (4, 4) for frame in FRAMES."""
        if frame == "uav":
            return kn.pose_matrix(np.array(state.p_w_uav), np.array(state.quat_w_uav))
        k, off = self._frame_offset(frame)
        g = self._pass(state, False)[1]
        return g[k] @ off

    def node_poses(self, state: State) -> Array:
        """World poses of the N+1 nodes (base, Gauss points, section ends, tip) (N+1, 4, 4): the
        pose recursion before eq:twist_SE3 (unlabelled)."""
        return self._pass(state, False)[1]

    def jacobian(self, state: State, frame: str = "tip") -> Array:
        """Body Jacobian of a frame w.r.t. nu = [eta_uav; q_dot] (6, 6 + n_q): V_frame = J nu.
        Paper eq:jacobian_general with the base columns Ad^-1 of the uav-to-frame transform."""
        if frame == "uav":
            J = np.zeros((6, self.nv))
            J[:, :6] = np.eye(6)
            return J
        k, off = self._frame_offset(frame)
        J = self._pass(state, False)[2][k]
        return se3.Ad_inv(off) @ J

    def jacobian_dot_nu(self, state: State, frame: str = "tip") -> Array:
        """J_dot nu (6,) of a frame: its body acceleration is J nu_dot + J_dot nu (the unlabelled
        J_dot recursion after eq:jacobian_general)."""
        if frame == "uav":
            return np.zeros(6)
        k, off = self._frame_offset(frame)
        out = self._pass(state, True)
        return se3.Ad_inv(off) @ out[5][k]

    def jacobian_dot(self, state: State, frame: str = "tip") -> Array:
        """J_dot (6, 6 + n_q) of a frame along the state's velocity (the unlabelled J_dot recursion
        after eq:jacobian_general)."""
        if frame == "uav":
            return np.zeros((6, self.nv))
        k, off = self._frame_offset(frame)
        return se3.Ad_inv(off) @ self._pass(state, True)[3][k]

    def camera_jacobian(self, state: State) -> tuple[Array, Array]:
        """(T_w_cam (4, 4), J_t (6, 4 + n_q)): camera body twist [w; v] (camera frame) per
        [v_x, v_y, v_z (world, m/s), yaw_rate (rad/s), q_dot], roll/pitch rates held at zero
        (the paper's convention: its virtual camera subsection removes the roll and pitch rates);
        the J_t of eq:final_control_law, the tip twist of eq:jacobian_general through Ad_{c_g_t}.
        ``tdacm.lines.virtual_camera_jacobian`` turns it into the virtual camera's twist."""
        self._check(state)
        eta = np.zeros(6) if self.fixed_base else np.array(state.eta_uav)
        return self._camera_jacobian(np.array(state.p_w_uav), np.array(state.quat_w_uav), eta,
                                     np.array(state.q), np.array(state.q_dot))

    def camera_jacobian_at(self, p_w_uav: object, quat_w_uav: object,
                           q: object) -> tuple[Array, Array]:
        """:meth:`camera_jacobian` of the state at rest at a UAV pose (p (3,) m, world; quat
        (4,) x y z w, normalised here) and arm strains q (n_q,): bit for bit the same as on
        ``initial_state(p_w_uav=p, quat_w_uav=quat, q=q, hover=False)``, without building the
        State (the controller's J_t after every vehicle and arm state: a third of the cost)."""
        quat = _vec(quat_w_uav, 4, "quat_w_uav")
        return self._camera_jacobian(_vec(p_w_uav, 3, "p_w_uav"), quat / np.linalg.norm(quat),
                                     np.zeros(6), _vec(q, self.n_q, "q"), np.zeros(self.n_q))

    def _camera_jacobian(self, p: Array, quat: Array, eta: Array, q: Array,
                         q_dot: Array) -> tuple[Array, Array]:
        g_w_u = kn.pose_matrix(p, quat)
        g, J, _, _, _ = kn.arm_pass(g_w_u, eta, q, q_dot, self._g_us, bs.XI_STAR, self.disc.H,
                                    self.disc.BZ, False)
        Jc = self._Ad_ct @ J[-1]
        R = quat_to_R(quat)
        Jt = np.zeros((6, 4 + self.n_q))
        Jt[:, 0:3] = Jc[:, 3:6] @ R.T
        Jt[:, 3] = Jc[:, 0:3] @ R.T[:, 2]
        Jt[:, 4:] = Jc[:, 6:]
        return g[-1] @ self._g_tc, Jt

    # -------------------------------------------------------------- dynamics
    def _uav_wrench(self, s: State) -> Array:
        w = np.zeros(6)
        if self.uav_control:
            w[:3] = s.thrust_torque[1:4]
            w[5] = s.thrust_torque[0]
        return w

    def _arm_inputs(self, inputs: Inputs | None) -> tuple[Array, Array, bool, Array]:
        if inputs is not None and self._last_inputs[0] is inputs:
            return self._last_inputs[1]
        out = self._convert_inputs(inputs)
        if inputs is not None:
            self._last_inputs = (inputs, out)
        return out

    def _convert_inputs(self, inputs: Inputs | None) -> tuple[Array, Array, bool, Array]:
        nt = self._td.shape[0]
        if inputs is None:
            return np.zeros(nt), np.zeros(nt), False, np.zeros(6)
        vals = _vec(inputs.arm_values, nt, "arm_values")
        if inputs.arm_mode == "tension":
            ten, disp, mode = vals, np.zeros(nt), False
        elif inputs.arm_mode == "displacement":
            ten, disp, mode = np.zeros(nt), vals, True
        else:
            raise ShapeError(f"expected arm_mode 'tension' or 'displacement', got "
                             f"{inputs.arm_mode!r}")
        return ten, disp, mode, _vec(inputs.W_tip_w, 6, "W_tip_w")

    def terms(self, state: State, inputs: Inputs | None = None) -> Terms:
        """All generalized terms (M, total force F, implicit Kt, Dt, energies) at a state."""
        self._check(state)
        ten, disp, mode, W = self._arm_inputs(inputs)
        eta = np.zeros(6) if self.fixed_base else np.array(state.eta_uav)
        M, F, Kt, Dt, g, J, info = kn.assemble(
            np.array(state.p_w_uav), np.array(state.quat_w_uav), eta, np.array(state.q),
            np.array(state.q_dot), self._uav_wrench(state), ten, disp, mode, W, True,
            self._g_us, bs.XI_STAR, self.disc.H, self.disc.BZ, self.disc.Bn, self.disc.w,
            self._Ma, self._Mp, self._Mu, self._K, self._D, self._td,
            self.params.arm.tendon_stiffness, self._l0, self._grav, self._r_c, self._wall_o,
            self._wall_n, self._wall)
        nt = self._td.shape[0]
        return Terms(M=M, F=F, Kt=Kt, Dt=Dt, g=g, J=J, p=float(info[0]), f_n=float(info[1]),
                     f_w=info[2:5].copy(), U_gravity=float(info[5]), U_elastic=float(info[6]),
                     U_contact=float(info[7]), tensions=info[8:8 + nt].copy(),
                     tendon_lengths=info[8 + nt:].copy())

    def mass_matrix(self, state: State) -> Array:
        """Generalized mass M(q) (6 + n_q, 6 + n_q), SPD. Renda et al. (2018) eq. of M."""
        return self.terms(state).M

    def coriolis_matrix(self, state: State) -> Array:
        """C(q, nu) with C nu = J^T (M_a J_dot nu + coad_eta M_a eta) summed over the body, and
        M_dot - 2 C skew-symmetric: C = sum w J^T (M_a J_dot - adbar(M_a eta) J)."""
        _, _, J, Jd, eta, _ = self._pass(state, True)
        C = np.zeros((self.nv, self.nv))
        eu = np.zeros(6) if self.fixed_base else np.array(state.eta_uav)
        C[:6, :6] = -lk.adbar(self._Mu * eu)
        w = self.disc.w
        for k in range(len(w)):
            Mk = w[k] * self._Ma + (self._Mp if k == len(w) - 1 else 0.0)
            if not np.any(Mk):
                continue
            C += J[k].T @ (Mk[:, None] * Jd[k] - lk.adbar(Mk * eta[k]) @ J[k])
        return C

    def energy(self, state: State) -> dict[str, float]:
        """Kinetic, elastic, gravity and contact energy (J)."""
        t = self.terms(state)
        nu = state.nu
        if self.fixed_base:
            nu = nu.copy()
            nu[:6] = 0.0
        T = 0.5 * float(nu @ t.M @ nu)
        return {"kinetic": T, "elastic": t.U_elastic, "gravity": t.U_gravity,
                "contact": t.U_contact, "total": T + t.U_elastic + t.U_gravity + t.U_contact}

    def step(self, state: State, inputs: Inputs, dt: float | None = None) -> State:
        """Advance one linearly-implicit step (FACTS GVS integrator; theta from params)."""
        self._check(state)
        h = self.params.dt if dt is None else float(dt)
        if not h > 0:
            raise ShapeError(f"expected dt > 0, got {h}")
        ten, disp, mode, W = self._arm_inputs(inputs)
        return self._advance(state, self._v_cmd(inputs), float(inputs.yaw_rate_cmd), ten, disp,
                             mode, W, h)

    def step_tension(self, state: State, v_w_cmd: Array, yaw_rate_cmd: float, tension: Array,
                     dt: float) -> State:
        """:meth:`step` with ``Inputs(v_w_cmd, yaw_rate_cmd, 'tension', tension)`` and no
        external wrench, for a caller that hands over arrays it built itself (the tendon drive
        of :mod:`tdacm.actuators`, every step): ``v_w_cmd`` (3,) m/s world and ``tension``
        (n_t,) N, float64, finite. Bit for bit the same step, without the per-step conversion
        and checks of an :class:`Inputs` (tests/model/test_model_dynamics.py compares them)."""
        nt = self._td.shape[0]
        if v_w_cmd.shape != (3,) or tension.shape != (nt,):
            raise ShapeError(f"expected v_w_cmd (3,) and tension ({nt},), got "
                             f"{v_w_cmd.shape}, {tension.shape}")
        self._check(state)
        return self._advance(state, v_w_cmd, float(yaw_rate_cmd), tension,
                             np.zeros(nt), False, np.zeros(6), float(dt))

    def _advance(self, state: State, v_cmd: Array, yaw_rate_cmd: float, ten: Array,
                 disp: Array, mode: bool, W: Array, h: float) -> State:
        if not h > 0:
            raise ShapeError(f"expected dt > 0, got {h}")
        x = self.packed(state)
        out, ok = sk.step_packed(x, v_cmd, yaw_rate_cmd, ten, disp, mode, W, h,
                                 self.params.theta, self.fixed_base, self.uav_control,
                                 *self._consts)
        if not ok:
            raise NumericalError(f"the step diverged at t = {state.t_ns * 1e-9:.4f} s")
        out.setflags(write=False)  # and so its views
        return self.unpacked(out, state.t_ns + round(h * 1e9))

    def packed(self, state: State) -> Array:
        """The state as the step kernels' packed vector (tdacm.model._step_kernels), read-only:
        the one :meth:`unpacked` made it from, or a fresh one."""
        last = self._last_packed
        return last[1] if last[0] is state else _pack(state)

    def unpacked(self, x: Array, t_ns: int) -> State:
        """The State of a read-only packed vector ``x`` (its first 21 + 2 n_q values): its
        arrays are views of x; the next :meth:`packed` of it returns x."""
        n, o = self.n_q, 13 + 2 * self.n_q
        new = State.__new__(State)  # the fields set without __init__'s nine object.__setattr__
        new.__dict__.update(p_w_uav=x[0:3], quat_w_uav=x[3:7], eta_uav=x[7:13],
                            q=x[13:13 + n], q_dot=x[13 + n:o], thrust_torque=x[o:o + 4],
                            v_int=x[o + 4:o + 7], yaw_ref=float(x[o + 7]), t_ns=t_ns)
        self._last_packed = (new, x if x.shape[0] == o + 8 else x[:o + 8])
        return new

    def _v_cmd(self, inputs: Inputs) -> Array:
        if self._last_v[0] is inputs:
            return self._last_v[1]
        v = _vec(inputs.v_w_cmd, 3, "v_w_cmd")
        self._last_v = (inputs, v)
        return v

    _last_v: tuple[object, Array] = (None, np.zeros(3))

    def tendon_lengths(self, q: object) -> Array:
        """Tendon lengths l_i(q) = int |nu + kappa x d_i| dX (m), (n_t,)."""
        lens, _ = kn.tendon_terms(_vec(q, self.n_q, "q"), bs.XI_STAR, self.disc.Bn,
                                  self.disc.w, self._td)
        return lens

    def strain_coords(self, strains: Sequence[str]) -> tuple[int, ...]:
        """Indices into q of the coordinates on the named strains (``STRAIN_NAMES``: 'bend_y'
        selects 'bend_y[s0,p0]', 'bend_y[s1,p0]', ...)."""
        unknown = sorted(set(strains) - set(STRAIN_NAMES))
        if unknown:
            raise ConfigError(f"unknown strains {unknown}: expected names from {STRAIN_NAMES}")
        out = tuple(i for i, lab in enumerate(self.labels) if lab.split("[")[0] in strains)
        if not out:
            raise ConfigError(f"the model has no coordinates on {list(strains)} ({self.labels})")
        return out

    def tendon_jacobian(self, q: object) -> Array:
        """G = dl/dq (n_t, n_q); the tendon generalized force is -G^T T."""
        _, G = kn.tendon_terms(_vec(q, self.n_q, "q"), bs.XI_STAR, self.disc.Bn, self.disc.w,
                               self._td)
        return G

    @property
    def tendon_rest_lengths(self) -> Array:
        return self._l0.copy()

    # --------------------------------------------------------------- sensors
    def observe(self, state: State, inputs: Inputs | None = None,
                rng: np.random.Generator | None = None) -> Observation:
        """Sensor view of a state. With rng, F/T noise (std from SensorParams) is added; the
        F/T bias is always added. The F/T reads the wall's wrench on the tool (massless tool)."""
        self._check(state)
        g, g_tip, p_c, f_n, F_ft = self._contact_wrench(state)
        lens, _ = kn.tendon_terms(np.array(state.q), bs.XI_STAR, self.disc.Bn, self.disc.w,
                                  self._td)
        ten, disp, mode, _ = self._arm_inputs(inputs)
        if mode:
            ten = self.params.arm.tendon_stiffness * np.maximum(disp + lens - self._l0, 0.0)
        else:
            ten = np.maximum(ten, 0.0)
        T_w_ft = g_tip @ self._g_tf
        T_w_uav = kn.pose_matrix(np.array(state.p_w_uav), np.array(state.quat_w_uav))
        if rng is not None:
            sp = self.params.sensors
            F_ft = F_ft + np.concatenate([rng.normal(0, sp.ft_torque_noise, 3),
                                          rng.normal(0, sp.ft_force_noise, 3)])
        return Observation(t_ns=state.t_ns, T_w_uav=T_w_uav, T_w_base=g[0], T_w_tip=g_tip,
                           T_w_cam=g_tip @ self._g_tc, T_w_ft=T_w_ft,
                           backbone=g[:, :3, 3].copy(), F_ft=F_ft, p=float(p_c),
                           f_n=float(f_n), tendon_lengths=lens, tendon_tensions=ten,
                           V_uav=np.array(state.eta_uav))

    def ft_wrench(self, state: State) -> Array:
        """The F/T reading of ``observe`` alone (no noise, bias added): [torque N m, force N]
        (6,) in the ``ft`` frame; for a sensor stream at the physics rate."""
        self._check(state)
        return self._contact_wrench(state)[4]

    def _contact_wrench(self, state: State) -> tuple[Array, Array, float, float, Array]:
        """(backbone poses g, tip pose, penetration p_c, normal force f_n, F_ft with bias)."""
        _, g, J, _, _, _ = self._pass(state, False)
        g_tip = g[-1]
        p_c, f_n, f_w = -math.inf, 0.0, np.zeros(3)
        if self._wall[0] > 0.5:
            eta = np.zeros(6) if self.fixed_base else np.array(state.eta_uav)
            nu = np.concatenate([eta, np.array(state.q_dot)])
            _, _, _, p_c, f_n, f_w = kn.contact_terms(
                g_tip, J[-1], nu, self._r_c, self._wall_o, self._wall_n, *self._wall[1:5])
        T_w_ft = g_tip @ self._g_tf
        x_c = g_tip[:3, 3] + g_tip[:3, :3] @ self._r_c
        R_ft = T_w_ft[:3, :3]
        f_ft = R_ft.T @ f_w
        r = R_ft.T @ (x_c - T_w_ft[:3, 3])
        F_ft = np.concatenate([se3.cross(r, f_ft), f_ft]) + np.asarray(self.params.sensors.ft_bias)
        return g, g_tip, p_c, f_n, F_ft

    def mocap(self, state: State, rng: np.random.Generator | None = None) -> dict[str, Array]:
        """Mocap poses {'uav', 'tip'} as (4, 4) world, with position/rotation noise from rng."""
        out = {"uav": self.pose(state, "uav"), "tip": self.pose(state, "tip")}
        if rng is not None:
            sp = self.params.sensors
            for k, g in out.items():
                g = g.copy()
                g[:3, :3] = g[:3, :3] @ se3.exp_so3(rng.normal(0, sp.mocap_rot_noise, 3))
                g[:3, 3] += rng.normal(0, sp.mocap_pos_noise, 3)
                out[k] = g
        return out

    def backbone(self, state: State, n: int = 21) -> Array:
        """n points (n, 3) in world along the backbone, evenly in X (Magnus sub-steps)."""
        from tdacm.model.kinematics import poses_at

        X = np.linspace(0.0, self.params.arm.length, n)
        return poses_at(self, state, X)[:, :3, 3]


def quat_of(R: Array) -> Array:
    """(x, y, z, w) of a rotation matrix (convenience re-export)."""
    return R_to_quat(R)
