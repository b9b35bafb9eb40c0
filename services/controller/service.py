"""Controller service: decode inputs -> :class:`tdacm.control.core.ControllerCore` -> publish.

Inputs: vision/lines, force/wrench, vehicle/state, arm/state, controller/reference, safety/state,
operator/cmd. Outputs: vehicle/cmd, arm/cmd, controller/status. The force loop runs on every
wrench sample and the vision loop on every lines message, from message stamps only (replay with
``tdacm resim`` gives the same commands). No numerics here.

Fail closed: the core obeys ``safety/state`` only while it is fresh (received within
``safety_deadline_s`` on this process's monotonic clock, services/runtime/safety_gate.py). When
it is missing or goes stale, the service hands the core a HOLD of its own (a
:class:`~tdacm.control.core.SafetyEvent` stamped with the newest input's stamp), so the commands
are holds from then on, until a fresh ``safety/state`` says otherwise. That event is not in a
recording: ``tdacm resim`` of a run in which the supervisor went silent differs there.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from schemas import arm_pb2, codec, controller_pb2, force_pb2, safety_pb2, vehicle_pb2, vision_pb2
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.commands import only_safer
from services.runtime.safety_gate import SafetyGate
from tdacm import safety as sf
from tdacm.control import core as cc
from tdacm.control.compliant import (
    APPROACH_SPEED_MAX,
    TENDON_DAMPING,
    TENDON_STRAINS,
    CompliantParams,
    tendon_inputs,
)
from tdacm.control.gains import (
    GainOverrides,
    GainsFile,
    LawGains,
    full_gains,
    law_gains,
    make_controller,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import HybridParams
from tdacm.control.linalg import DampingParams
from tdacm.control.pacing import Pacer
from tdacm.control.warm import warm_up
from tdacm.errors import ConfigError

if TYPE_CHECKING:
    from tdacm.model.params import Pose

KINEMATIC_CLOSING_SPEED_MAX = 0.005
"""m/s: the closing-speed cap on the kinematic plant (``closing_speed_max``'s default there)."""


class ControllerSettings(ServiceSettings):
    """Settings of the controller service (``--set key=value``)."""

    law: Literal["proposed", "pd_pi", "cismc"] = "proposed"
    gains_preset: Literal["tuned", "hand", "full"] | None = Field(
        None, description="the law's gains: 'tuned', the shipped gains file "
        "tdacm/control/gains/<law>_<plant>.yaml (plant 'ideal' for plant_dynamics 'kinematic', "
        "'full' for 'full'); 'hand', the law's defaults (tdacm.control.laws); 'full', the "
        "full dynamics' file <law>_full.yaml (hand-set) on either plant. None: 'tuned', or "
        "'full' with plant_dynamics 'full'")
    gains_file: str | None = Field(
        None, description="a tuned-gains YAML file (tdacm experiment tune writes "
        "<law>_<plant>.yaml) for the law in place of gains_preset")
    gains: GainOverrides = Field(
        default_factory=GainOverrides, description="gains set over the preset or file, per "
        "law (gains.proposed.C1_s=0.7); unset ones keep the preset's")
    projection: bool = Field(True, description="vision task projected off the force direction")
    adaptation_sign: Literal["lyapunov", "printed"] = "lyapunov"
    jacobian: Literal["model", "camera"] = Field("model", description="J_t from tdacm.model, "
                                                 "or the camera twist on a rigid mount")
    model_preset: str = Field("seed", description="tdacm.model preset for J_t and frames")
    plane: Literal["paper", "reference"] = "paper"
    k_e_hat: float | None = Field(
        None, gt=0.0, description="N/m, the law's wall stiffness; None: the paper's "
        "(HybridParams') or, with plant_dynamics 'full', the gains file's k_e_hat (the UAV's "
        "contact admittance; <law>_full.yaml's where the file has none)")
    n_lines_max: int = Field(8, ge=1)
    force_limit_N: float = Field(15.0, gt=0.0)
    contact_threshold_N: float = Field(
        0.1, ge=0.0, description="N: f_n above it is contact (mode), above the F/T noise")
    approach_threshold: float = Field(0.05, ge=0.0)
    closing_speed_max: float | None = Field(
        None, ge=0.0, description="m/s: the probe closes on the wall at most this fast, in "
        "and out of contact (bounds the overshoot of a loop delay; 0: the law as printed); "
        "None: KINEMATIC_CLOSING_SPEED_MAX, or 0 with plant_dynamics 'full', whose option caps "
        "the approach itself (approach_speed_max)")
    delay_compensation_s: float = Field(
        0.0, ge=0.0, description="s of loop delay (wrench sensed -> command acting) the force "
        "channel compensates, a Smith predictor on k_e_hat (tdacm.control.delay); over a bus "
        "the uncompensated law limit-cycles past about 25 ms (docs/control.md); 0: the law as "
        "printed")
    lines_timeout_s: float = Field(0.2, gt=0.0)
    wrench_timeout_s: float = Field(0.02, gt=0.0)
    state_timeout_s: float = Field(0.1, gt=0.0)
    vision_hold_s: float = Field(
        0.15, ge=0.0, description="s: features older than this are not servoed on (the "
        "vision feedback is off, the force loop goes on) until the next image or the lines "
        "timeout; above the camera period plus the vision latency; 0: never")
    retreat_speed: float = Field(0.05, ge=0.0)
    auto_start: bool = False
    max_speed: float = Field(1.0, gt=0.0)
    max_yaw_rate: float = Field(1.0, gt=0.0)
    pinv_sigma_min: float | None = Field(
        None, gt=0.0, description="singular value of L and J_t below which their pseudo-"
        "inverses are damped (tdacm.control.linalg.damped_pinv); raise it with arm_strains "
        "that cannot roll the camera, where J_t loses a rank; None: 1e-3, or TENDON_DAMPING's "
        "with plant_dynamics 'full'")
    pinv_mu_max: float | None = Field(None, ge=0.0, description="damping at a singular value "
                                      "of 0; None: 1e-2, or TENDON_DAMPING's (full)")
    arm_strains: list[str] | None = Field(
        None, description="strains the arm is commanded on (tdacm.model.params.STRAIN_NAMES, "
        "e.g. [bend_y, bend_z] for a tendon-driven rod, which neither twists nor stretches "
        "under its tendons); None: every strain of the model (the paper's kinematic plant)")
    command_rate_hz: float = Field(
        0.0, ge=0.0, description="Hz of stamp time: vehicle/cmd and arm/cmd at most this often "
        "(the loop still steps on every input; a mode or hold change goes out at once; "
        "tdacm.control.pacing). 0: on every step")
    status_rate_hz: float = Field(0.0, ge=0.0, description="Hz: controller/status likewise")
    safety_deadline_s: float = Field(sf.SAFETY_DEADLINE_S, gt=0.0, description="s: a "
                                     "safety/state older than this (or none yet) holds")
    plant_dynamics: Literal["kinematic", "full"] = Field(
        "kinematic", description="the plant the law is set up for. 'full': the compliant-plant "
        "option (tdacm.control.compliant: the force through the UAV's translation, the approach "
        "capped at approach_speed_max) with the full-dynamics gains and k_e_hat "
        "(tdacm/control/gains/<law>_full.yaml; gains still override) and, unless set, the "
        "bending strains with J_t damped below 0.2 (docs/full_dynamics.md, 2026-12-22). "
        "'kinematic': the law as printed with the tuned gains")
    model_basis: str | None = Field(
        None, description="jacobian 'model': the strain basis of the model, the same as the "
        "arm/state it reads (the sim's basis); None: the dynamics' own "
        "(tdacm.model.params.plant_basis: quadratic with plant_dynamics 'full', the preset's "
        "constant section otherwise)")
    arm_inputs: Literal["strains", "tendons"] = Field(
        "strains", description="plant_dynamics 'full': the law's arm inputs. 'strains': every "
        "bending coordinate of the model; 'tendons': only the directions the tendons can "
        "realise (tdacm.control.compliant.tendon_rate_basis; differs from 'strains' on a "
        "multi-term strain basis)")
    approach_speed_max: float = Field(
        APPROACH_SPEED_MAX, gt=0.0, description="m/s: with plant_dynamics 'full', the force "
        "channel closes on the wall at most this fast out of contact (the vision twist is not "
        "limited)")
    T_tip_cam_file: str | None = Field(
        None, description="T_tip_camera.yaml (tdacm calibrate hand-eye): the camera's pose in "
        "the tip frame, in place of the model preset's (jacobian 'model'); None = the preset's")

    @model_validator(mode="before")
    @classmethod
    def _gains_before_issue19(cls, data: Any) -> Any:
        """Settings as written before the typed gains (a log's settings record): ``tuned``
        false is ``gains_preset`` 'hand', and flat ``gains`` keys go to the law's section."""
        if not isinstance(data, dict) or ("tuned" not in data and not isinstance(
                data.get("gains"), dict)):
            return data
        data = dict(data)
        if data.pop("tuned", True) is False and data.get("gains_preset") is None:
            data["gains_preset"] = "hand"
        gains = dict(data.get("gains") or {})
        flat = {k: gains.pop(k) for k in list(gains) if k not in GainOverrides.model_fields}
        if flat:
            law = data.get("law", "proposed")
            gains[law] = {**(gains.get(law) or {}), **flat}
        data["gains"] = gains
        return data


def _calibrated_T_tip_cam(st: ControllerSettings) -> Pose:
    """``T_tip_cam_file`` (``tdacm calibrate hand-eye``) as the model's ``Pose``."""
    from tdacm.calibration.handeye import from_yaml
    from tdacm.model.params import Pose
    from tdacm.quat import R_to_quat

    assert st.T_tip_cam_file is not None
    try:
        T = from_yaml(Path(st.T_tip_cam_file).read_text())
    except OSError as e:
        raise ConfigError(f"T_tip_cam_file: {e}") from None
    q = R_to_quat(T[:3, :3])
    return Pose(xyz=tuple(float(v) for v in T[:3, 3]),
                quat_xyzw=tuple(float(v) for v in q))


def _gains_file(st: ControllerSettings) -> tuple[Path, GainsFile] | None:
    """The gains file these settings name (``gains_file``, or the preset's shipped file; None
    for the preset 'hand'); ConfigError (exit 2) on a file that is missing, of another law, or
    with an unknown, missing or rejected gain."""
    full = st.plant_dynamics == "full"
    preset = st.gains_preset or ("full" if full else "tuned")
    if st.gains_file is not None:
        path = Path(st.gains_file)
    elif preset == "hand":
        return None
    else:
        path = packaged_gains_path(st.law, "full" if full or preset == "full" else "ideal")
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"gains file {path}: {e.strerror} (tuned gains come from "
                          "tdacm experiment tune --install)") from None
    f = parse_gains_yaml(text, str(path))
    if f.law != st.law:
        raise ConfigError(f"gains file {path} holds the gains of {f.law}, not of {st.law}")
    return path, f


def controller_gains(st: ControllerSettings) -> tuple[LawGains, str]:
    """The law's gains these settings give (``gains_file`` or ``gains_preset``, then the
    ``gains`` set over them) and where they came from; ConfigError (exit 2) on a bad file
    (:func:`_gains_file`)."""
    named = _gains_file(st)
    if named is None:
        return st.gains.apply(law_gains(st.law)), "the law's defaults"
    path, f = named
    return st.gains.apply(f.model()), f"{path} ({f.provenance.describe()})"


def controller_k_e_hat(st: ControllerSettings) -> float:
    """N/m: the law's k_e_hat. ``k_e_hat`` where set (a settings file may carry every field,
    so a value given is told from a default by None, not by model_fields_set); else the
    paper's (HybridParams') on the kinematic plant, and on the full one the gains file's, or
    the shipped <law>_full.yaml's where the file has none (an ideal-plant file, the preset
    'hand')."""
    if st.k_e_hat is not None:
        return st.k_e_hat
    if st.plant_dynamics != "full":
        return HybridParams.k_e_hat
    named = _gains_file(st)
    if named is not None and named[1].k_e_hat is not None:
        return named[1].k_e_hat
    return full_gains(st.law).contact_stiffness()


def build_core(st: ControllerSettings) -> cc.ControllerCore:
    """The pure core these settings describe (also used by ``tdacm resim``)."""
    system, T_tip_ft, axis, sign, Q = None, np.eye(4), (0.0, 0.0, 1.0), 1.0, None
    if st.jacobian == "model":
        from tdacm.model import CoupledSystem, SimParams
        from tdacm.model.params import plant_basis
        from tdacm.model.tool import tool_axis

        params = SimParams.preset(st.model_preset)
        basis = plant_basis(st.plant_dynamics, st.model_basis)
        if basis is not None:
            params = params.with_basis(basis)
        if st.T_tip_cam_file is not None:
            params = params.model_copy(update={"T_tip_cam": _calibrated_T_tip_cam(st)})
        system = CoupledSystem(params)
        T_tip_ft = params.T_tip_ft.matrix()
        tool = tool_axis(params)  # tool axis = tip x; F_ft = the wall's wrench on the tool
        axis, sign, Q = tool.axis_tip, tool.force_sign, tool.Q_cam
    elif st.T_tip_cam_file is not None:
        raise ConfigError("T_tip_cam_file needs jacobian='model' (the camera Jacobian does not "
                          "use T_tip_cam)")
    arm_coords, arm_basis = None, None
    if st.arm_strains is not None:
        if system is None:
            raise ConfigError("arm_strains needs jacobian='model'")
        arm_coords = system.strain_coords(st.arm_strains)
    full = st.plant_dynamics == "full"
    # None: the plant's own default (a settings file may carry every field, so a value given
    # is told from a default by None, not by model_fields_set)
    closing_speed_max = st.closing_speed_max if st.closing_speed_max is not None else (
        0.0 if full else KINEMATIC_CLOSING_SPEED_MAX)
    plain = DampingParams()
    damping = DampingParams(
        st.pinv_sigma_min if st.pinv_sigma_min is not None else (
            TENDON_DAMPING.sigma_min if full else plain.sigma_min),
        st.pinv_mu_max if st.pinv_mu_max is not None else (
            TENDON_DAMPING.mu_max if full else plain.mu_max))
    compliant = None
    if st.plant_dynamics == "full":  # docs/full_dynamics.md, 2026-12-22
        if system is None:
            raise ConfigError("plant_dynamics='full' needs jacobian='model'")
        if st.arm_strains is None:
            arm_coords = system.strain_coords(TENDON_STRAINS)
        n_arm = system.n_q if arm_coords is None else len(arm_coords)
        if st.arm_inputs == "tendons" and st.arm_strains is None:
            # a multi-term strain basis: command only what the tendons can realise
            # (tdacm.control.compliant.tendon_rate_basis), not the S-bends they cannot
            arm_basis = tendon_inputs(system, TENDON_STRAINS)
            n_arm = arm_basis.shape[1]
        compliant = CompliantParams.for_uav_arm(n_arm, approach_speed_max=st.approach_speed_max)
    ctrl = make_controller(st.law, controller_gains(st)[0], projection=st.projection,
                           k_e_hat=controller_k_e_hat(st), n_lines_max=st.n_lines_max,
                           adaptation_sign=st.adaptation_sign,
                           closing_speed_max=closing_speed_max,
                           delay_compensation_s=st.delay_compensation_s,
                           contact_threshold_N=st.contact_threshold_N,
                           damping=damping, compliant=compliant,
                           **({"Q": tuple(float(x) for x in Q)} if Q is not None else {}))
    return cc.ControllerCore(cc.CoreParams(
        controller=ctrl, law=st.law, jacobian=st.jacobian, system=system, plane=st.plane,
        T_tip_ft=T_tip_ft, tool_axis_tip=axis, force_sign=sign, force_limit_N=st.force_limit_N,
        contact_threshold_N=st.contact_threshold_N, approach_threshold=st.approach_threshold,
        lines_timeout_s=st.lines_timeout_s, wrench_timeout_s=st.wrench_timeout_s,
        state_timeout_s=st.state_timeout_s, vision_hold_s=st.vision_hold_s,
        retreat_speed=st.retreat_speed,
        auto_start=st.auto_start, max_speed=st.max_speed, max_yaw_rate=st.max_yaw_rate,
        arm_coords=arm_coords, arm_basis=arm_basis))


_ACTIONS = {v.number: v.name for v in safety_pb2.OperatorCommand.Action.DESCRIPTOR.values}


class ControllerService(Service[ControllerSettings]):
    name = "controller"
    settings_type = ControllerSettings

    def setup(self) -> None:
        self.core = build_core(self.settings)
        self.log.info("%s gains from %s", self.settings.law, controller_gains(self.settings)[1])
        # compile the law's kernels now, on a throwaway core, not at the first wrench
        # (seconds without numba's disk cache: a stale command at start)
        if not self.resim and warm_up(self.core.params) == 0:
            self.log.warning("the kernel warm-up never reached the law; the first steps "
                             "compile it")
        self.pub_vehicle = self.publisher("vehicle/cmd", vehicle_pb2.VehicleCommand, express=True)
        self.pub_arm = self.publisher("arm/cmd", arm_pb2.ArmCommand, express=True)
        self.pub_status = self.publisher("controller/status", controller_pb2.ControllerStatus)
        self.pace_vehicle = Pacer(self.settings.command_rate_hz)
        self.pace_arm = Pacer(self.settings.command_rate_hz)
        self.pace_status = Pacer(self.settings.status_rate_hz)
        # the seq of the lines and wrench the core holds, in every status: which inputs a step
        # ran on, for tdacm resim (a receive ring that replaced a sample leaves no other trace)
        self.lines_seq = self.wrench_seq = self.vehicle_seq = self.arm_seq = 0
        self.reference_seq = 0
        # declared first: the loop drains inputs in declaration order, so the supervisor's word
        # is applied before a backlog of wrenches, not after it
        # on_stale: the loop wakes at the deadline itself and steps the core's HOLD there
        self.safety = SafetyGate(self, self.settings.safety_deadline_s, handler=self.on_safety,
                                 queue=4, on_stale=self._check_safety)
        # the core starts held (no service starts in OK): the supervisor's first fresh state
        # lets it go. Its outputs (a hold, before any input) are not sent; tdacm resim builds
        # the service the same way, so a log replays from the same state
        self.core.step(cc.SafetyEvent(0, int(sf.Level.HOLD), (0.0, 0.0, 0.0)))
        self._held_stale = True  # the core holds for a missing/stale safety/state
        self._last_stamp_ns = 0
        # with every input dead nothing else steps the core: the hold must still go out
        # (not under tdacm resim: no clock there, the log's samples come in order)
        if not self.resim:
            self.every(min(0.05, self.settings.safety_deadline_s / 3), self._check_safety)
        self.subscribe("operator/cmd", safety_pb2.OperatorCommand, self.on_operator, queue=4,
                       newer_only=True, safe=only_safer)
        # newest sample only: a loop that falls behind (a loaded CPU) steps on the latest
        # measurement instead of working through a backlog, which would add its length to the
        # loop's latency; the skipped samples are counted (health: drops)
        self.subscribe("vision/lines", vision_pb2.LineFeatures, self.on_lines, queue=1,
                       stale_after_s=self.settings.lines_timeout_s)
        self.subscribe("force/wrench", force_pb2.WrenchStamped, self.on_wrench, queue=1,
                       stale_after_s=self.settings.wrench_timeout_s)
        # held inputs: the core keeps only the latest of each, so a queue would only lag
        self.subscribe("vehicle/state", vehicle_pb2.VehicleState, self.on_vehicle, queue=1,
                       stale_after_s=self.settings.state_timeout_s)
        self.subscribe("arm/state", arm_pb2.ArmState, self.on_arm, queue=1)
        self.subscribe("controller/reference", controller_pb2.Reference, self.on_reference,
                       queue=1)

    # ------------------------------------------------------------------ decode
    def on_lines(self, m: vision_pb2.LineFeatures) -> None:
        ls = codec.decode_lines(m)
        self.lines_seq = m.header.seq  # the core holds every lines event it is fed
        self._feed(cc.LinesEvent(ls.stamp_ns, ls.ids, ls.s), m.header.seq)

    def on_wrench(self, m: force_pb2.WrenchStamped) -> None:
        F = codec.decode_wrench_vector(m.wrench)  # [m; f] N m, N in ft
        self.wrench_seq = m.header.seq
        self._feed(cc.WrenchEvent(m.header.stamp_ns, F), m.header.seq)

    def on_vehicle(self, m: vehicle_pb2.VehicleState) -> None:
        self.vehicle_seq = m.header.seq
        p, quat = codec.decode_pose(m.pose)
        self._feed(cc.VehicleEvent(m.header.stamp_ns, p, quat), m.header.seq)

    def on_arm(self, m: arm_pb2.ArmState) -> None:
        self.arm_seq = m.header.seq
        a = codec.decode_arm_state(m)
        self._feed(cc.ArmEvent(a.stamp_ns, a.q, a.q_dot), m.header.seq)

    def on_reference(self, m: controller_pb2.Reference) -> None:
        self.reference_seq = m.header.seq
        self._feed(codec.decode_reference(m), m.header.seq)

    def on_safety(self, m: safety_pb2.SafetyState) -> None:
        d = codec.decode_vector3(m.retreat_direction, what="SafetyState.retreat_direction")
        self._feed(cc.SafetyEvent(m.header.stamp_ns, int(m.level), tuple(d.tolist())),
                   m.header.seq)

    def on_operator(self, m: safety_pb2.OperatorCommand) -> None:
        self._feed(cc.OperatorEvent(m.header.stamp_ns, _ACTIONS.get(m.action, "NONE")),
                   m.header.seq)

    # ------------------------------------------------------------------ fail closed
    def _check_safety(self, now_ns: int = 0) -> None:
        """Hand the core a HOLD once when safety/state is missing or goes stale."""
        if self.safety.decide().fresh:
            self._held_stale = False
        elif not self._held_stale:
            self._held_stale = True
            self._step(cc.SafetyEvent(self._last_stamp_ns, int(sf.Level.HOLD), (0.0, 0.0, 0.0)),
                       0)

    # ------------------------------------------------------------------ encode
    def _feed(self, ev: cc.Event, seq: int) -> None:
        self._last_stamp_ns = max(self._last_stamp_ns, ev.stamp_ns)
        if not isinstance(ev, cc.SafetyEvent):
            self._check_safety()
        self._step(ev, seq)

    def _step(self, ev: cc.Event, seq: int) -> None:
        # wall and CPU time: on a saturated host the wall time is mostly the other processes'
        # (the thread waits for a core); the CPU time is the step's own cost
        # (the CPU clock read inside the wall clock's interval, so that it spans no more)
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        outs = self.core.step(ev)
        c1 = time.thread_time_ns()
        compute, compute_cpu = time.perf_counter_ns() - t0, c1 - c0
        for o in outs:
            if isinstance(o, cc.VehicleCmd):
                if not self.pace_vehicle.due(o.stamp_ns, o.hold):
                    continue
                self.pub_vehicle.put(codec.vehicle_command(o.stamp_ns, o.velocity_w, o.yaw_rate,
                                                           hold=o.hold))
            elif isinstance(o, cc.ArmCmd):
                if not self.pace_arm.due(o.stamp_ns, o.mode):
                    continue
                mode = (arm_pb2.ArmCommand.STRAIN_RATE if o.mode == "strain_rate"
                        else arm_pb2.ArmCommand.HOLD)
                self.pub_arm.put(codec.arm_command(o.stamp_ns, mode, o.values))
            else:
                if o.mode == "safe":
                    self.health.count("safe_steps")
                if o.vision_held:
                    self.health.count("vision_held_steps")
                self.health.set_fault("safe", active=o.mode == "safe", detail=o.reason)
                if not self.pace_status.due(o.stamp_ns, (o.mode, o.trigger, o.vision_held)):
                    continue
                self.pub_status.put(codec.controller_status(
                    o.stamp_ns, o.e_s, o.delta_s_hat, o.q_dot_des, mode=o.mode, law=o.law,
                    trigger=o.trigger, e_f=o.e_f, f_n=o.f_n, delta_f_hat=o.delta_f_hat,
                    damped_pinv=o.damped_pinv, sigma_min=o.sigma_min, n_lines=o.n_lines,
                    compute_ns=compute, compute_cpu_ns=compute_cpu, input_seq=seq,
                    reason=o.reason, vision_held=o.vision_held, lines_seq=self.lines_seq,
                    wrench_seq=self.wrench_seq, vehicle_seq=self.vehicle_seq,
                    arm_seq=self.arm_seq, reference_seq=self.reference_seq))


def main(argv: list[str] | None = None) -> int:
    return run_service(ControllerService, argv)
