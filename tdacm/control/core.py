"""ControllerCore: the stamp-driven, pure core of the controller service (and of ``tdacm resim``).

Events in, commands out, nothing else: no clock, no bus. Every event carries ``stamp_ns`` (when
its data was sensed); the core computes from stamps only, so feeding the same events in the same
order gives bit-identical outputs.

    core = ControllerCore(CoreParams(...))
    for ev in events:                       # LinesEvent, WrenchEvent, VehicleEvent, ArmEvent,
        outputs = core.step(ev)             # ReferenceEvent, SafetyEvent, OperatorEvent
        # outputs: list of VehicleCmd, ArmCmd, Status

``core_step(params, state, event) -> (state, outputs)`` is the functional form.

Loops: the force loop runs on every :class:`WrenchEvent` and the vision loop on every
:class:`LinesEvent`; each runs one control-law step with the latest other inputs held, with
dt = stamp - stamp of the previous step (events with dt <= 0 update the inputs only). After
idle or safe, the first triggering event holds and starts the clock ("starting").

Modes: ``idle`` (until an operator START or ``auto_start``), ``free_flight`` (no contact,
||e_s|| above ``approach_threshold``), ``approach`` (no contact, ||e_s|| below it), ``contact``
(f_n > contact threshold), ``safe`` (safety level not OK, force above ``force_limit_N``, or an
input older than its timeout): zero-velocity hold and zero strain rates, plus a retreat along
the optical axis when the supervisor asks for RETREAT. A force-limit trip is latched until the
operator sends RESET_SAFETY or START. Features older than ``vision_hold_s`` (an image that
stopped coming, before the lines timeout makes the loop safe) are *held*: the vision feedback is
off for that step and the force loop goes on (``Status.vision_held``).

Kinematics: ``jacobian="model"`` builds J_t from ``tdacm.model`` (UAV x, y, z, yaw and the arm
strains) in the paper's virtual camera (its subsection "Projection Compensation Employing
Virtual Camera", which has no label; ``tdacm.lines.virtual_camera``: the real
camera's origin, zero roll and pitch, the UAV's yaw; the features are rotated into it and J_t is
its twist, ``lines.virtual_camera_jacobian``), ``jacobian="camera"``
treats the controllable rates as the camera twist and maps it to a UAV world velocity and yaw
rate (no arm motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from operator import is_
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm.control.core_params import CoreParams as CoreParams
from tdacm.control.events import PAPER_PLANE_CAM as PAPER_PLANE_CAM
from tdacm.control.events import ArmCmd as ArmCmd
from tdacm.control.events import ArmEvent as ArmEvent
from tdacm.control.events import Event as Event
from tdacm.control.events import LinesEvent as LinesEvent
from tdacm.control.events import Mode as Mode
from tdacm.control.events import OperatorEvent as OperatorEvent
from tdacm.control.events import Output as Output
from tdacm.control.events import ReferenceEvent as ReferenceEvent
from tdacm.control.events import SafetyEvent as SafetyEvent
from tdacm.control.events import Status as Status
from tdacm.control.events import VehicleCmd as VehicleCmd
from tdacm.control.events import VehicleEvent as VehicleEvent
from tdacm.control.events import WrenchEvent as WrenchEvent
from tdacm.control.fastpath import evolve
from tdacm.control.laws import ClosingHistory, ControlInputs, ControllerState
from tdacm.errors import ShapeError, StateError
from tdacm.quat import unit_quat_to_R

Array = NDArray[np.float64]

@dataclass(frozen=True)
class CoreState:
    """Everything the core remembers: the law's state, the latest inputs and the mode."""

    law_state: ControllerState
    mode: Mode = Mode.IDLE
    latched: str = ""
    safety_level: int = 0
    retreat_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lines: LinesEvent | None = None
    wrench: WrenchEvent | None = None
    f_n: float = 0.0
    vehicle: VehicleEvent | None = None
    arm: ArmEvent | None = None
    reference: ReferenceEvent | None = None
    last_step_ns: int | None = None
    started: bool = False
    geometry: Geometry | None = None  # of the held lines/reference/vehicle/arm, reused per wrench
    # the last states (oldest first): the lines are de-rotated with the attitude and arm shape
    # at their capture, not at the step that uses them (_capture_state)
    vehicle_hist: tuple[VehicleEvent, ...] = ()
    arm_hist: tuple[ArmEvent, ...] = ()


@dataclass(frozen=True)
class Geometry:
    """The part of a loop step that the wrench does not change: the features seen, e_s, L and
    J_t at the held lines, reference, vehicle and arm state (virtual camera frame).

    The force loop steps at the wrench rate (1 kHz) while these inputs change at 30-100 Hz, so
    :func:`core_step` computes it once per change of its inputs; ``inputs`` holds those events
    and a match is by identity (held events are never mutated), so reuse is exact. Its two
    halves change apart: the kinematics (T_w_cam, J, J_t) with the vehicle and arm state, the
    features (e_s, L) with the lines and the reference (and the state at the lines' capture);
    a new Geometry keeps the half whose inputs (``kin_inputs``, ``feature_inputs``) are the
    same objects, so L and J_t stay the same arrays and the law keeps their pseudo-inverses
    (``tdacm.control.fastpath``). Its arrays are read-only.
    """

    inputs: tuple[Any, ...]  # (lines, reference, vehicle, arm) events it was computed from
    common: tuple[int, ...]  # line ids both seen and referenced (never empty)
    T_w_cam: Array           # (4, 4) world <- real camera
    J: Array | None          # (6, n) model camera Jacobian; None for jacobian="camera"
    e_s: Array               # (2N,) s_d - s in the virtual camera
    s_d_dot: Array           # (2N,) 1/s
    L: Array                 # (2N, 6) interaction matrix at s_d - e_s
    J_t: Array | None        # (6, n) the virtual camera's twist (lines.virtual_camera_jacobian)
    R_vc_cam: Array | None = None          # (3, 3) real -> virtual camera at the latest state
    e_norm: float = 0.0                    # ||e_s||
    kin_inputs: tuple[Any, ...] = ()       # the events T_w_cam, J, R_vc_cam, J_t come from
    feature_inputs: tuple[Any, ...] = ()   # the events common, e_s, s_d_dot, L come from

    def matches(self, st: CoreState) -> bool:
        return all(map(is_, self.inputs, _geometry_inputs(st)))


def _same(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return len(a) == len(b) and all(map(is_, a, b))


def _frozen(a: Array) -> Array:
    a.flags.writeable = False
    return a


def _geometry_inputs(st: CoreState) -> tuple[Any, ...]:
    return (st.lines, st.reference, st.vehicle, st.arm)


def normal_force(F_ft: Array, p: CoreParams) -> float:
    """f_n = Q Ad*_{t_g_f} F_f (the paper's unlabelled equation after eq:error_main): the force
    along the tool axis in `tip` (N)."""
    F = np.asarray(F_ft, dtype=float)
    if F.shape != (6,):
        raise ShapeError(f"expected a wrench (6,), got {F.shape}")
    F_tip = p.coAd_tip_ft @ F
    return float(p.signed_tool_axis @ F_tip[3:])


_I3 = np.eye(3)
_I3.flags.writeable = False
_I4 = np.eye(4)  # copied: np.eye costs several us a call
_I4.flags.writeable = False


def _kinematics(p: CoreParams, st: CoreState) -> tuple[Array, Array | None, Array]:
    """(T_w_cam, J (6, n) real camera or None for 'camera', R_vc_cam real -> virtual camera
    (``lines.virtual_camera_rotation``; identity for 'camera', whose features stay in the real
    camera)) at the latest vehicle/arm state."""
    if st.vehicle is None:
        raise StateError("no vehicle/state yet")
    R_w_uav = unit_quat_to_R(st.vehicle.quat_w_uav)
    if p.jacobian == "camera":
        # the camera rides the UAV rigidly: use the model's fixed geometry if given
        T_w_uav = _I4.copy()
        T_w_uav[:3, :3], T_w_uav[:3, 3] = R_w_uav, st.vehicle.p_w_uav
        return T_w_uav @ p.T_uav_cam, None, _I3
    S = p.system
    q = np.zeros(S.n_q) if st.arm is None else st.arm.q
    T_w_cam, J_t = S.camera_jacobian_at(st.vehicle.p_w_uav, st.vehicle.quat_w_uav, q)
    return T_w_cam, J_t, lines.virtual_camera_rotation(T_w_cam, R_w_uav)


def _hold(stamp: int, n_q: int) -> list[Output]:
    return [VehicleCmd(stamp, np.zeros(3), 0.0, True), ArmCmd(stamp, "hold", np.zeros(n_q))]


def _status(stamp: int, st: CoreState, p: CoreParams, trigger: str, reason: str = "",
            out: Any = None, vision_held: bool = False) -> Status:
    if out is None:
        return Status(stamp, st.mode.value, p.law, np.zeros(0), 0.0, st.f_n, np.zeros(0), 0.0,
                      np.zeros(0), False, 0.0, 0 if st.lines is None else len(st.lines.ids),
                      trigger, reason)
    sigma = min(out.L_report.sigma_min, out.J_report.sigma_min)
    n_lines = 0 if st.lines is None else len(st.lines.ids)
    return Status(stamp, st.mode.value, p.law, out.e_s, out.e_f, st.f_n, out.Delta_hat_s,
                  out.Delta_hat_f, out.q_dot_des, out.damped, sigma, n_lines, trigger, reason,
                  vision_held)


HISTORY_N = 64
"""Vehicle and arm states kept for :func:`_capture_state`: 0.64 s at 100 Hz, well past the
features' latency (40-85 ms on the shared 2-core box, docs/control.md)."""


def _at(hist: tuple[Any, ...], stamp_ns: int) -> Any:
    """The newest event of ``hist`` (oldest first) stamped at or before ``stamp_ns``, else
    the oldest one."""
    for ev in reversed(hist):
        if ev.stamp_ns <= stamp_ns:
            return ev
    return hist[0]


def _capture_state(st: CoreState, stamp_ns: int) -> CoreState:
    """``st`` with the vehicle and arm states of the moment the lines were captured.

    The virtual camera removes the UAV's roll and pitch (and, on the model, the arm's bend)
    from what the camera saw, so it must use the attitude the camera had then. The newest
    state instead rotates 40-85 ms old lines by the attitude change since: on the full
    dynamics, where the UAV tilts to accelerate, that feeds the tilt rate back into the image
    error, and the distributed loop oscillated and lost the view within 3 s (in process the
    lines were rotated at capture and held). ``st`` itself when the newest states are older
    than the lines (the kinematic plant, or a still vehicle)."""
    veh = st.vehicle if not st.vehicle_hist else _at(st.vehicle_hist, stamp_ns)
    arm = st.arm if not st.arm_hist else _at(st.arm_hist, stamp_ns)
    if veh is st.vehicle and arm is st.arm:
        return st
    return evolve(st, vehicle=veh, arm=arm)


def _geometry(p: CoreParams, st: CoreState, ref: ReferenceEvent, ln: LinesEvent,
              prev: Geometry | None = None) -> Geometry | None:
    """:class:`Geometry` of the held inputs, or None when no line seen is referenced; the
    half of ``prev`` whose inputs are unchanged is kept (the same arrays)."""
    common = tuple(i for i in ln.ids if i in ref.ids)
    if not common:
        return None
    model = p.jacobian == "model"
    kin_in = (st.vehicle, st.arm) if model else (st.vehicle,)
    if prev is not None and prev.R_vc_cam is not None and _same(prev.kin_inputs, kin_in):
        T_w_cam, J, R_vc_cam, J_t = prev.T_w_cam, prev.J, prev.R_vc_cam, prev.J_t
    else:
        T_w_cam, J, R_vc_cam = _kinematics(p, st)
        J_t = None
        if J is not None:
            J_t = _frozen(p.law_jacobian(lines.virtual_camera_jacobian(J, R_vc_cam)))
    plane_ref = p.plane == "reference" and len(ref.plane_w) == 4
    cap = _capture_state(st, ln.stamp_ns) if J is not None else st
    feat_in = (ln, ref, cap.vehicle, cap.arm) if J is not None else (ln, ref)
    if plane_ref:  # the plane is moved into the latest camera
        feat_in = (*feat_in, *kin_in)
    if prev is not None and prev.common == common and _same(prev.feature_inputs, feat_in):
        return Geometry(_geometry_inputs(st), prev.common, T_w_cam, J, prev.e_s, prev.s_d_dot,
                        prev.L, J_t, R_vc_cam, prev.e_norm, kin_in, feat_in)
    s_rows = np.asarray(ln.s, dtype=float).reshape(-1, 2)
    s_seen = np.stack([s_rows[ln.ids.index(i)] for i in common])
    if J is not None:
        R_cap = R_vc_cam if cap is st else _kinematics(p, cap)[2]
        s_seen = lines.rotate_lines(s_seen, R_cap)
    r_idx = [ref.ids.index(i) for i in common]
    rows = np.array([[2 * j, 2 * j + 1] for j in r_idx]).ravel()
    s_d = np.asarray(ref.s_d)[rows]
    e_s = lines.feature_error(s_d, s_seen.ravel())
    s_al = s_d - e_s
    if plane_ref:
        T_w_vc = T_w_cam.copy()
        T_w_vc[:3, :3] = T_w_cam[:3, :3] @ R_vc_cam.T  # lines.virtual_camera's (J) or T_w_cam
        planes = np.tile(lines.plane_in_camera(ref.plane_w, T_w_vc), (len(common), 1))
    else:
        planes = np.tile(PAPER_PLANE_CAM, (len(common), 1))
    L = lines.stack_interaction(s_al, planes)
    return Geometry(_geometry_inputs(st), common, T_w_cam, J, _frozen(e_s),
                    _frozen(np.asarray(ref.s_d_dot)[rows]), _frozen(L), J_t, R_vc_cam,
                    float(np.linalg.norm(e_s)), kin_in, feat_in)


def _same_reference(held: ReferenceEvent | None, ev: ReferenceEvent) -> bool:
    """Whether ``ev`` repeats the held reference's values (its stamp aside, which no step
    reads). The reference service sends the set-point at 100 Hz and it changes a few times a
    run; a repeat keeps the held event, and with it the geometry computed from it (e_s, L and
    the law's pseudo-inverses, :class:`Geometry`): a step on equal values gives equal bits."""
    if held is None:
        return False
    return (held.ids == ev.ids and _same_bits((held.f_dn, held.f_dn_dot), (ev.f_dn, ev.f_dn_dot))
            and _same_bits(held.plane_w, ev.plane_w) and _same_bits(held.s_d, ev.s_d)
            and _same_bits(held.s_d_dot, ev.s_d_dot))


def _same_bits(a: Any, b: Any) -> bool:
    """Equal dtype, shape and bytes (so -0.0 is not 0.0, as a sign function would see it)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _intake(p: CoreParams, st: CoreState, ev: Event,
            n_q: int) -> tuple[CoreState, str | None, list[Output]]:
    """Take one event into the state: (state, the trigger of a loop step or None, outputs).

    A wrench or lines event triggers a loop step; vehicle, arm and reference events are only
    held; a safety level other than OK and an operator STOP hold at once."""
    t = ev.stamp_ns
    # evolve: dataclasses.replace, cheaper (several per wrench; tdacm.control.fastpath)
    if isinstance(ev, WrenchEvent):
        return evolve(st, wrench=ev, f_n=normal_force(ev.F_ft, p)), "wrench", []
    if isinstance(ev, LinesEvent):
        return evolve(st, lines=ev), "lines", []
    if isinstance(ev, VehicleEvent):
        return evolve(st, vehicle=ev, vehicle_hist=(*st.vehicle_hist[1 - HISTORY_N:], ev)), None, []
    if isinstance(ev, ArmEvent):
        return evolve(st, arm=ev, arm_hist=(*st.arm_hist[1 - HISTORY_N:], ev)), None, []
    if isinstance(ev, ReferenceEvent):
        if _same_reference(st.reference, ev):
            return st, None, []
        return replace(st, reference=ev), None, []
    if isinstance(ev, SafetyEvent):
        st = replace(st, safety_level=int(ev.level), retreat_w=ev.retreat_direction)
        if ev.level != 0:
            st = replace(st, mode=Mode.SAFE)
            return st, None, [*_hold(t, n_q), _status(t, st, p, "safety", f"safety level {ev.level}")]
        return st, None, []
    if isinstance(ev, OperatorEvent):
        if ev.action in ("START", "RESET_SAFETY"):
            st = replace(st, started=ev.action == "START" or st.started, latched="")
        elif ev.action == "STOP":
            st = replace(st, started=False, mode=Mode.IDLE)
            return st, None, [*_hold(t, n_q), _status(t, st, p, "operator", "stopped")]
        return st, None, []
    raise StateError(f"unknown event type {type(ev).__name__}")


def _gate(p: CoreParams, st: CoreState, t: int) -> tuple[CoreState, str]:
    """Whether a loop step may run at ``t`` (ns): (state, why not; "" when it may). The force
    limit latches; a latch, a safety level, a missing or a stale input closes the gate."""
    if st.f_n > p.force_limit_N:
        st = replace(st, latched=f"force {st.f_n:.2f} N > limit {p.force_limit_N:.2f} N")
    if st.latched:
        return st, st.latched
    if st.safety_level != 0:
        return st, f"safety level {st.safety_level}"
    if st.lines is None or st.reference is None or st.vehicle is None or st.wrench is None:
        return st, "waiting for lines, reference, vehicle state and wrench"
    ages = {"lines": (t - st.lines.stamp_ns) * 1e-9, "wrench": (t - st.wrench.stamp_ns) * 1e-9,
            "vehicle": (t - st.vehicle.stamp_ns) * 1e-9}
    limits = {"lines": p.lines_timeout_s, "wrench": p.wrench_timeout_s, "vehicle": p.state_timeout_s}
    stale = [k for k in ages if ages[k] > limits[k]]
    if stale:
        return st, "stale " + ", ".join(f"{k} {1e3 * ages[k]:.0f} ms" for k in stale)
    return st, ""


def _safe(p: CoreParams, st: CoreState, t: int, n_q: int, trigger: str,
          reason: str) -> tuple[CoreState, list[Output]]:
    """The closed gate's outputs: hold, or on a RETREAT (safety level 2) back off at
    ``retreat_speed`` along the supervisor's direction (or the optical axis, when none)."""
    st = replace(st, mode=Mode.SAFE, last_step_ns=None)
    outs = _hold(t, n_q)
    if st.safety_level == 2 and st.vehicle is not None:
        d = np.asarray(st.retreat_w, dtype=float)
        if not np.linalg.norm(d) > 1e-9:  # no direction given: back off the optical axis
            T_w_c, _, _ = _kinematics(p, st)
            d = -T_w_c[:3, 2]
        outs[0] = VehicleCmd(t, p.retreat_speed * d / np.linalg.norm(d), 0.0, False)
    return st, [*outs, _status(t, st, p, trigger, reason)]


def _commands(p: CoreParams, t: int, geo: Geometry, qd: Array) -> tuple[VehicleCmd, ArmCmd]:
    """The law's rates as vehicle/cmd (world velocity, capped; yaw rate, clipped) and arm/cmd
    (strain rates on the model; hold on the camera core, whose rates are the camera's twist)."""
    if geo.J is None:
        R = geo.T_w_cam[:3, :3]
        v_w = R @ qd[3:]
        yaw_rate = float((R @ qd[:3])[2])
        arm = ArmCmd(t, "hold", np.zeros(0))
    else:
        v_w, yaw_rate = qd[:3], float(qd[3])
        arm = ArmCmd(t, "strain_rate", p.strain_rates(qd[4:]))
    sp = math.sqrt(float(v_w.dot(v_w)))  # np.linalg.norm(v_w)'s own arithmetic
    if sp > p.max_speed:
        v_w = v_w * (p.max_speed / sp)
    yaw_rate = min(max(yaw_rate, -p.max_yaw_rate), p.max_yaw_rate)  # np.clip's value
    return VehicleCmd(t, np.asarray(v_w, float), yaw_rate, False), arm


def _loop_step(p: CoreParams, st: CoreState, t: int, dt: float, geo: Geometry,
               ref: ReferenceEvent, ln: LinesEvent, trigger: str) -> tuple[CoreState, list[Output]]:
    """The law's step on the held geometry and the newest force (eq:final_control_law), the
    mode it leaves (contact, approach or free flight) and the commands."""
    max_ids = p.controller.params.n_lines_max
    if max(geo.common) >= max_ids:
        raise ShapeError(f"line id {max(geo.common)} >= n_lines_max {max_ids}")
    age_ns = t - ln.stamp_ns
    held = p.vision_hold_s > 0.0 and age_ns > round(p.vision_hold_s * 1e9)  # exact in ns
    inp = ControlInputs(dt=dt, e_s=geo.e_s, s_d_dot=geo.s_d_dot, L=geo.L, J_t=geo.J_t,
                        f_n=st.f_n, f_dn=ref.f_dn, f_dn_dot=ref.f_dn_dot, line_ids=geo.common,
                        vision_held=held)
    law_state, out = p.controller.step(st.law_state, inp)
    if st.f_n > p.contact_threshold_N:
        mode = Mode.CONTACT
    else:
        mode = Mode.APPROACH if geo.e_norm <= p.approach_threshold else Mode.FREE_FLIGHT
    st = evolve(st, law_state=law_state, mode=mode, last_step_ns=t, geometry=geo)
    vehicle, arm = _commands(p, t, geo, out.q_dot_des)
    reason = f"vision held: lines {1e-6 * age_ns:.0f} ms old" if held else ""
    return st, [vehicle, arm, _status(t, st, p, trigger, reason, out, held)]


def core_step(p: CoreParams, st: CoreState, ev: Event) -> tuple[CoreState, list[Output]]:
    """One event (module doc): its intake, then on a wrench or lines event the gate, the law's
    step and the commands. Pure."""
    n_q = 0 if p.system is None or p.jacobian == "camera" else p.system.n_q
    st, trigger, outs = _intake(p, st, ev, n_q)
    if trigger is None:
        return st, outs
    t = ev.stamp_ns
    if not (st.started or p.auto_start):
        st = replace(st, mode=Mode.IDLE, last_step_ns=None)
        return st, [*_hold(t, n_q), _status(t, st, p, trigger, "idle")]
    st, reason = _gate(p, st, t)
    if reason:
        return _safe(p, st, t, n_q, trigger, reason)
    if st.last_step_ns is None:  # (re)starting: hold this event, step from the next one
        # nothing is in flight after a hold: the delay compensation starts over
        st = replace(st, mode=Mode.FREE_FLIGHT, last_step_ns=t,
                     law_state=replace(st.law_state, closing=ClosingHistory()))
        return st, [*_hold(t, n_q), _status(t, st, p, trigger, "starting")]
    dt = (t - st.last_step_ns) * 1e-9
    if dt <= 0.0:
        return st, []
    ref, ln = st.reference, st.lines
    if ref is None or ln is None:  # the gate checked them; keeps the types narrow
        raise StateError("a loop step without lines or a reference")
    geo = st.geometry
    if geo is None or not geo.matches(st):
        geo = _geometry(p, st, ref, ln, geo)
        if geo is None:
            st = replace(st, mode=Mode.SAFE, last_step_ns=None)
            return st, [*_hold(t, n_q), _status(t, st, p, trigger, "no reference line seen")]
    return _loop_step(p, st, t, dt, geo, ref, ln, trigger)


class ControllerCore:
    """Stateful wrapper over :func:`core_step` for the service and ``tdacm resim``.

    ``step(event) -> outputs`` (list of VehicleCmd, ArmCmd, Status); ``state`` is the current
    :class:`CoreState`; ``reset()`` starts over. Deterministic in the event sequence.
    """

    def __init__(self, params: CoreParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.state = CoreState(law_state=self.params.controller.init_state(),
                               started=self.params.auto_start)

    def step(self, event: Event) -> list[Output]:
        self.state, outs = core_step(self.params, self.state, event)
        return outs

    def run(self, events: list[Event]) -> list[Output]:
        """All outputs of an event sequence, in order (sorted by stamp, ties kept in order)."""
        outs: list[Output] = []
        for ev in sorted(events, key=lambda e: e.stamp_ns):
            outs.extend(self.step(ev))
        return outs
