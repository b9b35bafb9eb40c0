"""A law option for the compliant plant: the force through the UAV, rate action on the chain.

On the full dynamics (UAV with its velocity/attitude inner loop, tendon-driven GVS arm, probe on
a frictionless wall; docs/full_dynamics.md) the printed composition of eq:final_control_law
maps the whole camera twist through J_t^+. Three things then go wrong:

- the force channel's twist is spread over the UAV and the arm, but tendons parallel to the
  backbone cannot stretch the arm: only the UAV's translation builds the push;
- the chain (UAV yaw hold, tendon-stiffened arm, probe lever) is softened by the push, and
  every law commands *rates*: yaw_ref and the tendon drive's q_ref are integrals of the
  command, so the laws have only integral action on the chain's deflection;
- out of contact the force channel's speed term closes on the wall at whatever speed the law
  asks, and the nearly undamped contact of a 2.4 kg vehicle bounces.

:class:`CompliantParams` changes only the composition (``tdacm.control.laws.compose``), so
every controller (CFTSMC, PD/PI, CISMC, and :class:`~tdacm.control.delay.DelayCompensated`
around them) can use it; ``HybridParams.compliant = None`` is the law as printed, bit for bit.
With it, for the controllable rates u = [v_x, v_y, v_z (world), yaw_rate, q_dot (arm)]:

    V_vis = L^+ P u_s                                (vision; P: the projection variant if on)
    v_f   = k_e_hat^-1 u_f + r_f                     (m/s along Q; capped out of contact)
    V_f   = L^+ L lambda_1 v_f
    u     = J_t^+ V_vis,  and in the UAV translation columns u[force_cols] += J_f^+ V_f
                                                     (J_f = J_t[:, force_cols])

and the rate action ``u_i -= rate_gains[i] * u_meas_i`` on the measured rates (the UAV's yaw
rate about world z and the strain rates of ``arm/state``). On a rate interface, commanding
-g times the measured rate moves the inner loop's reference by -g times the deflection: the
yaw hold's stiffness k_R = w_yaw^2 J_z becomes (1 + g) k_R, and the tendon drive's q_ref moves
against the arm's deflection, so the arm's actuated stiffness becomes (1 + g) times the
tendons'. It vanishes at rest, so it leaves the vision task's equilibrium where it was.

With ``rate_null_space`` the rate action is projected onto the null space of J_t first,
``u -= (I - J_t^+ J_t) (g * u_meas)``: it damps only the motions that leave the (virtual)
camera where it is, the redundant directions of the chain (on the virtual camera's J_t, whose
roll and pitch rows are zero, the bending and UAV-translation combinations that only tilt the
real camera; on a multi-term basis also the S-bends), and leaves the vision and force tasks
exactly as without it (J_t times the correction is zero). Unprojected, the damping of a
direction the task also uses fights the task: the chatter measured below.

Measured on the seed rod's full dynamics (docs/full_dynamics.md, 2026-12-22): at 75 % of the
chain's critical load the force path and the approach cap are what Test 1 needs, with force
gains for the UAV's admittance (``tdacm/control/gains/<law>_full.yaml``,
:func:`tdacm.control.gains.full_gains`). The rate action is off by default: g = 2 on the yaw
and bending rates, direct or in the null space, loses the contact; g = 0.5 on the bending
rates holds Test 1 but raises the first impact (1.06 N direct, 1.25 N in the null space,
against 0.98 N without).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from tdacm.control.linalg import DampingParams
from tdacm.errors import ConfigError, ShapeError

Array = NDArray[np.float64]

APPROACH_SPEED_MAX = 0.005
"""m/s: the force channel's default approach cap out of contact (``CompliantParams``, and the
controller service's ``approach_speed_max``), written here once."""

TENDON_STRAINS = ("bend_y", "bend_z")
"""What a tendon drive actuates (parallel tendons neither twist nor usefully stretch the rod):
on the full dynamics the law commands these strains only
(``tdacm.experiments.compliant.run_model(strains=...)``)."""
TENDON_DAMPING = DampingParams(sigma_min=0.2, mu_max=0.2)
"""The real camera's J_t over the bending strains lacks the camera roll about the arm axis
(singular value 0 on a straight arm), hence this damping below 0.2, as in deploy/hil.yaml
(docs/control.md 11). The virtual camera's J_t has no roll or pitch row, so its inverse is not
damped (smallest singular value of its four rows 0.77 on the seed arm, straight or bent); it stays
as a guard."""


@dataclass(frozen=True)
class CompliantParams:
    """Settings of the compliant-plant composition (module doc). Units:

    force_cols: indices into the controllable rates (the columns of J_t) that carry the force
    channel; default (0, 1, 2), the UAV's world velocity (m/s). approach_speed_max (m/s, > 0):
    out of contact (f_n <= ``HybridParams.contact_threshold``) the force speed v_f is capped
    at it (closing only; backing off is not limited). Unlike ``closing_speed_max`` it leaves
    the vision twist alone. rate_gains (dimensionless, one per controllable rate, or empty for
    none): u_i -= rate_gains[i] * u_meas_i, the rate action on the measured rates
    (``ControlInputs.rates_meas``: [v_w (3) m/s, yaw rate rad/s, strain rates 1/m/s]).
    rate_null_space: project the rate action onto the null space of J_t (module doc), so it
    damps the chain's redundant motions without touching the camera's.
    """

    force_cols: tuple[int, ...] = (0, 1, 2)
    approach_speed_max: float = APPROACH_SPEED_MAX
    rate_gains: tuple[float, ...] = ()
    rate_null_space: bool = False

    def __post_init__(self) -> None:
        if not self.force_cols or len(set(self.force_cols)) != len(self.force_cols) or min(
                self.force_cols) < 0:
            raise ConfigError(f"force_cols: expected distinct indices >= 0, got {self.force_cols}")
        if not self.approach_speed_max > 0.0:
            raise ConfigError(
                f"approach_speed_max must be > 0 m/s, got {self.approach_speed_max}")
        if not all(np.isfinite(g) and g >= 0.0 for g in self.rate_gains):
            raise ConfigError(f"rate_gains must be finite and >= 0, got {self.rate_gains}")

    @cached_property
    def force_index(self) -> slice | list[int]:
        """``force_cols`` as an index: a slice where they are consecutive (the usual 0, 1, 2;
        the same elements, cheaper than a list)."""
        c = self.force_cols
        if list(c) == list(range(c[0], c[0] + len(c))):
            return slice(c[0], c[0] + len(c))
        return list(c)

    @cached_property
    def force_cols_array(self) -> NDArray[np.int64]:
        """``force_cols`` (k,) as a read-only int64 array (the compiled composition's)."""
        a = np.asarray(self.force_cols, dtype=np.int64)
        a.flags.writeable = False
        return a

    @staticmethod
    def for_uav_arm(n_arm: int, yaw_gain: float = 0.0, arm_gain: float = 0.0,
                    approach_speed_max: float = APPROACH_SPEED_MAX, uav_gain: float = 0.0,
                    null_space: bool = False) -> CompliantParams:
        """The usual layout [v_x, v_y, v_z, yaw_rate, n_arm strain rates]: the force through
        the UAV's translation, ``uav_gain`` on the UAV's velocity, ``yaw_gain`` on the yaw
        rate and ``arm_gain`` on every strain rate; ``null_space``: ``rate_null_space``."""
        gains = (*([float(uav_gain)] * 3), float(yaw_gain), *([float(arm_gain)] * n_arm))
        return CompliantParams((0, 1, 2), approach_speed_max,
                               gains if any(gains) else (), null_space)


def force_speed(p: CompliantParams, v_f: float, f_n: float, contact_threshold: float) -> float:
    """v_f (m/s, along Q) with the approach cap applied out of contact."""
    if f_n <= contact_threshold and v_f > p.approach_speed_max:
        return p.approach_speed_max
    return v_f


def split_rates(p: CompliantParams, J_t: Array, J_pinv: Array, V_vis: Array, V_f: Array,
                rates_meas: Array | None, J_f_pinv: Array | None = None) -> Array:
    """The controllable rates (n_u,): J_t^+ V_vis, plus J_f^+ V_f in ``force_cols``, minus the
    rate action. J_t (6, n_u), J_pinv (n_u, 6), V_vis and V_f (6,) [w; v] in the camera;
    J_f_pinv: ``np.linalg.pinv(J_t[:, force_cols])`` if the caller has it (the laws keep it
    per J_t), else computed here."""
    n_u = J_t.shape[1]
    if max(p.force_cols) >= n_u:
        raise ShapeError(f"force_cols {p.force_cols} out of range for {n_u} controllable rates")
    q_dot = J_pinv @ V_vis
    cols = list(p.force_cols)
    J_f_inv = cast(Array, np.linalg.pinv(J_t[:, cols])) if J_f_pinv is None else J_f_pinv
    q_dot[p.force_index] += J_f_inv @ V_f
    if p.rate_gains:
        if len(p.rate_gains) != n_u:
            raise ShapeError(f"rate_gains: expected {n_u} entries, got {len(p.rate_gains)}")
        if rates_meas is None or np.shape(rates_meas) != (n_u,):
            raise ShapeError(f"rate action needs the measured rates ({n_u},) "
                             "(ControlInputs.rates_meas)")
        d = np.asarray(p.rate_gains) * np.asarray(rates_meas, dtype=float)
        if p.rate_null_space:
            d = d - J_pinv @ (J_t @ d)  # (I - J^+ J) d: no camera motion
        q_dot = q_dot - d
    return q_dot


def tendon_rate_basis(G: Array, coords: tuple[int, ...] | list[int],
                      groups: dict[str, list[int]] | None = None, tol: float = 1e-9) -> Array:
    """The arm's input directions that the tendons can realise: (n_q, m), orthonormal columns.

    ``G`` (n_t, n_q): the tendon Jacobian dl/dq at the straight arm
    (``CoupledSystem.tendon_jacobian``); ``coords``: the strain coordinates the drive acts on
    (e.g. every bending coordinate, ``CoupledSystem.strain_coords(('bend_y', 'bend_z'))``);
    ``groups`` (optional): the same coordinates split per strain, e.g. {'bend_y': [...], ...},
    each giving its own directions, so that a one-term basis keeps its coordinates as they are.

    A tendon's length is set by the curvature integrated along it, so on a strain basis with
    more than one term per bending strain (sections, polynomials) most strain-rate directions
    leave every tendon length unchanged: the S-bends of docs/envelope.md. A law that commands
    them asks for motion the drive cannot make, while its model says the camera moves; the
    columns returned span the rest, the row space of G on ``coords`` (right singular vectors
    with singular values above ``tol`` times the largest). Each column's sign puts its largest
    entry positive. On one constant section they are the unit vectors of ``coords``, so the
    law's inputs are the strain rates themselves."""
    G = np.asarray(G, dtype=np.float64)
    if G.ndim != 2:
        raise ShapeError(f"G: expected (n_t, n_q), got shape {G.shape}")
    n_q = G.shape[1]
    parts = list(groups.values()) if groups else [list(coords)]
    if sorted(i for g in parts for i in g) != sorted(coords):
        raise ConfigError(f"groups {groups} do not split coords {list(coords)}")
    cols = []
    for idx in parts:
        if not idx or not all(0 <= i < n_q for i in idx):
            raise ConfigError(f"coords: expected indices in 0..{n_q - 1}, got {idx}")
        _, sv, Vt = np.linalg.svd(G[:, idx])
        if sv.size == 0 or sv[0] <= 0.0:
            raise ConfigError(f"the tendons do not act on coordinates {idx}")
        for k in np.flatnonzero(sv > tol * sv[0]):
            v = np.zeros(n_q)
            v[idx] = Vt[k]
            j = int(np.argmax(np.abs(v)))
            v *= np.sign(v[j])
            if len(idx) == 1:
                v[idx] = 1.0  # exactly the coordinate (a one-term basis is unchanged)
            cols.append(v)
    return np.stack(cols, axis=1)


def tendon_inputs(system: Any, strains: tuple[str, ...] = ("bend_y", "bend_z")) -> Array:
    """:func:`tendon_rate_basis` of a ``tdacm.model.CoupledSystem`` on ``strains``, one
    group per strain, at the straight arm: (n_q, m) arm input directions for the law."""
    G = system.tendon_jacobian(np.zeros(system.n_q))
    groups = {name: list(system.strain_coords([name])) for name in strains}
    return tendon_rate_basis(G, list(system.strain_coords(strains)), groups)
