"""Tendon motors on CAN (ODrive CAN Simple through python-can) <-> ``arm/cmd`` / ``arm/state``.

``arm/cmd`` modes (``tdacm.v1.ArmCommand``): STRAIN_RATE (q_dot, integrated to q and mapped to
tendon pulls ``l0 - l(q)`` with the arm model of ``model_preset``; only the ``arm_strains``
coordinates, bending, are integrated: tendons neither twist the rod nor measurably shorten it,
so other rates are dropped and counted; entering the mode continues from the pulls held, so the
pretension is kept), TENDON_DISPLACEMENT (m,
pull > 0), TENDON_TENSION (N, torque control ``tau = T r_spool``) and HOLD. Every target is
clamped to the travel and speed limits; a correction keeps each tendon's estimated tension in
``[tension_min, tension_max]`` (taut, never slack). A command older than ``cmd_timeout_s`` holds
the tendons where they are. A motor error or a lost heartbeat holds all tendons and raises a
fault. Motor i on CAN node ``node_ids[i]``: position ``rev = zero_rev_i + direction_i * pull /
(2 pi r)``, with ``zero_rev`` from ``calibration_file`` (``tdacm calibrate tendons``) if given.

Start-up and enabling, per axis: write ``axis0.config.watchdog_timeout`` (``watchdog_timeout_s``)
and ``axis0.config.enable_watchdog`` over RxSdo (ids from the firmware's ``endpoints_json``) and
read both back (TxSdo); only then request closed loop. While an axis is not in closed loop its
target is its measured pull (nothing winds up); the first set-point in closed loop is the
measured position, and from there targets move at ``max_speed``. The heartbeat's
Procedure_Result tells a refused request: after ``enable_retries`` requests (backoff doubling
from 0.5 s) the axis is given up and reported (health fault ``axis_not_enabled.<node>`` with
the Procedure_Result name). Every tick sends each enabled (or enabling) axis a set-point, which
feeds its watchdog; if this process dies the drives disarm after ``watchdog_timeout_s``. At
``safety/state`` FAILSAFE every node gets Estop (0x002).

``arm/state``: tendon_length (pull, m), tendon_velocity (m/s), tendon_tension (N, from the
torque estimate: ``T = tau / r``), q and q_dot estimated from the tendons (damped least squares
on the model's tendon map, over the ``arm_strains`` coordinates; the others are reported 0),
and ``fault`` bits: 1<<i motor i error, 1<<(8+i) motor i heartbeat
lost, 1<<16 stale command, 1<<17 travel limit, 1<<18 a tension limit overrides the command (taut
keeping or over-tension), 1<<19 not enabled, 1<<20 held by ``safety/state`` (level HOLD or
worse, or no ``safety/state`` fresher than ``safety_deadline_s``: fail closed,
services/runtime/safety_gate.py; the tendons hold where they are, taut, until a fresh OK).
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Literal

import can
import numpy as np
from pydantic import Field, model_validator

from schemas import arm_pb2, codec, safety_pb2
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.commands import only_safer
from services.runtime.safety_gate import SafetyGate
from services.tendons.can_link import open_bus, recv_frame
from services.tendons.enable import AxisEnabler, MotorFeedback
from services.tendons.odrive_can import CanSimple, load_endpoints
from tdacm import safety as sf
from tdacm.devices import odrive as od
from tdacm.errors import ConfigError, DecodeError
from tdacm.tendons import TendonModel

log = logging.getLogger("tendons")

FAULT_STALE, FAULT_TRAVEL, FAULT_TENSION, FAULT_DISABLED = 1 << 16, 1 << 17, 1 << 18, 1 << 19
FAULT_SAFETY = 1 << 20  # the safety supervisor's latched decision holds the tendons
TENSION_ACTIVE_M = 1e-4  # a taut/tension correction larger than this is reported (bit 18)
ESTOP_REPEAT_S = 0.5  # Estop is resent while FAILSAFE lasts (a frame can be lost)


class TendonsSettings(ServiceSettings):
    """Settings of the tendons service (``tdacm run tendons --set key=value``)."""

    can_interface: Literal["socketcand", "socketcan", "virtual"] = "socketcand"
    can_channel: str = "can0"
    socketcand_host: str = "127.0.0.1"
    socketcand_port: int = Field(29536, ge=1, le=65535)
    bitrate_bps: float = Field(1e6, gt=0)
    node_ids: list[int] = Field(default_factory=lambda: [0, 1, 2, 3])
    direction: list[int] = Field(default_factory=lambda: [1, 1, 1, 1],
                                 description="+1 if positive motor turns pull the tendon")
    zero_rev: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0],
                                  description="motor position (rev) of the straight arm")
    calibration_file: str | None = Field(
        None, description="tendons.yaml (tdacm calibrate tendons): its zero_rev replaces "
        "zero_rev; its node_ids, direction and spool_radius must be these")
    spool_radius: float = Field(0.01, gt=0, description="m")
    model_preset: str = Field("seed", description="tdacm.model preset: tendon geometry")
    arm_strains: list[str] = Field(
        default_factory=lambda: ["bend_y", "bend_z"],
        description="strains the tendons move (tdacm.model.params.STRAIN_NAMES)")
    tendon_radius: float | None = Field(None, gt=0, description="m; overrides the preset")
    rate_hz: float = Field(200.0, gt=0, le=500, description="setpoints per motor (<= 500)")
    state_rate_hz: float = Field(100.0, gt=0, le=500)
    cmd_timeout_s: float = Field(0.2, gt=0)
    safety_deadline_s: float = Field(sf.SAFETY_DEADLINE_S, gt=0, description="s: a "
                                     "safety/state older than this (or none yet) holds")
    heartbeat_timeout_s: float = Field(0.5, gt=0)
    travel_min: float = -0.03
    travel_max: float = 0.03
    max_speed: float = Field(0.05, gt=0, description="m/s")
    tension_min: float = Field(1.0, ge=0, description="N: below this a tendon is slack")
    tension_max: float = Field(40.0, gt=0)
    tension_hysteresis: float = Field(0.5, ge=0, description="N inside the band edges")
    preload_tension: float = Field(3.0, ge=0, description="N: the tendons are wound to this "
                                   "before the first arm/cmd (pretension on enable)")
    taut_gain: float = Field(0.02, ge=0, description="m/(N s): winds a slack tendon in")
    auto_enable: bool = True
    enable_retries: int = Field(3, ge=1, description="closed-loop requests per axis before it "
                                "is given up and reported (axis_not_enabled.<node>)")
    enable_timeout_s: float = Field(10.0, gt=0, description="s one closed-loop request may "
                                    "take (start-up calibration) before it counts as failed")
    watchdog_timeout_s: float = Field(
        0.5, ge=0, description="s: each ODrive's axis watchdog, set at start-up; with no frame "
        "for this long the drive disarms. 0 leaves the drives' watchdogs alone (logged opt-out)")
    endpoints_json: str | None = Field(
        None, description="the drives' firmware flat_endpoints.json (RxSdo ids of "
        "axis0.config.watchdog_timeout and axis0.config.enable_watchdog)")
    feedback_rates_hz: dict[str, float] = Field(
        default_factory=lambda: {"heartbeat": 10.0, "encoder": 200.0, "iq": 20.0,
                                 "torques": 100.0},
        description="cyclic rates configured on the ODrives (for the bus load check)")
    max_bus_load: float = Field(0.8, gt=0, le=1)

    @model_validator(mode="after")
    def _check(self) -> TendonsSettings:
        n = len(self.node_ids)
        if not self.tension_min <= self.preload_tension < self.tension_max:
            raise ValueError(f"expected tension_min <= preload_tension < tension_max, got "
                             f"{self.preload_tension}")
        if len(self.direction) != n or len(self.zero_rev) != n:
            raise ValueError(f"expected direction and zero_rev for {n} motors, got "
                             f"{len(self.direction)} and {len(self.zero_rev)}")
        if self.watchdog_timeout_s > 0:
            if self.endpoints_json is None:
                raise ValueError(
                    "the ODrive watchdog (watchdog_timeout_s > 0) needs endpoints_json: the "
                    "flat_endpoints.json of the drives' firmware (the motor emulator's is "
                    "services/tendons/emulator_endpoints.json); watchdog_timeout_s=0 opts out")
            load_endpoints(self.endpoints_json)
            if self.watchdog_timeout_s < 10.0 / self.rate_hz:
                raise ValueError(f"expected watchdog_timeout_s >= 10 set-point periods "
                                 f"({10.0 / self.rate_hz:.3f} s), got {self.watchdog_timeout_s}")
        f = self.feedback_rates_hz
        load = od.bus_load(od.odrive_schedule(
            n, command_rate_hz=self.rate_hz, encoder_rate_hz=f.get("encoder", 0.0),
            heartbeat_rate_hz=f.get("heartbeat", 0.0), iq_rate_hz=f.get("iq", 0.0),
            torques_rate_hz=f.get("torques", 0.0)), self.bitrate_bps)
        if load > self.max_bus_load:
            raise ValueError(f"bus load {load:.0%} exceeds max_bus_load {self.max_bus_load:.0%}"
                             f" at {self.bitrate_bps:.0f} bit/s: lower rate_hz or feedback rates")
        return self

    def limits(self) -> od.TendonLimits:
        return od.TendonLimits(travel_min=self.travel_min, travel_max=self.travel_max,
                               max_speed=self.max_speed, tension_min=self.tension_min,
                               tension_max=self.tension_max, taut_gain=self.taut_gain,
                               hysteresis=self.tension_hysteresis)


class TendonsService(Service[TendonsSettings]):
    name = "tendons"
    settings_type = TendonsSettings

    def setup(self) -> None:
        s = self.settings
        self.n = len(s.node_ids)
        self.cs = CanSimple()
        self.limits = s.limits()
        self.preload = od.TendonLimits(**{**vars(self.limits), "tension_min": max(
            s.preload_tension, s.tension_min)})
        self.model = TendonModel(s.model_preset, s.tendon_radius, s.arm_strains)
        if self.model.l0.shape[0] != self.n:
            raise ConfigError(f"the model has {self.model.l0.shape[0]} tendons, "
                              f"node_ids name {self.n} motors")
        self.dirs = np.asarray(s.direction, dtype=float)
        self.zero = np.asarray(s.zero_rev, dtype=float)
        if s.calibration_file is not None:
            self.zero = load_zero(s)
            self.log.info("zero_rev %s from %s", self.zero.round(5).tolist(), s.calibration_file)
        self.bus = open_bus(s)
        self._lock = threading.Lock()
        self.motors = [MotorFeedback() for _ in range(self.n)]
        self.index = {node: i for i, node in enumerate(s.node_ids)}
        self.target: np.ndarray | None = None  # shaped pull targets (m)
        self.correction = np.zeros(self.n)
        self.q_cmd = np.zeros(self.model.n_q)
        self.q_est = np.zeros(self.model.n_q)
        self.pull_offset = np.zeros(self.n)  # STRAIN_RATE: pulls held at entry - pulls(q_cmd)
        self.prev_mode: int = arm_pb2.ArmCommand.HOLD
        self.unactuated = np.ones(self.model.n_q, dtype=bool)
        self.unactuated[self.model.coords] = False
        self.ctrl_mode = [-1] * self.n
        self.enabler = AxisEnabler(s, self.health, self.send, self._set_control_mode)
        self.estop_at: float | None = None
        self.fault_bits = 0
        self.pub = self.publisher("arm/state", arm_pb2.ArmState)
        self.cmd = self.subscribe("arm/cmd", arm_pb2.ArmCommand, queue=1,
                                  stale_after_s=s.cmd_timeout_s, validate=self._validate,
                                  newer_only=True, safe=only_safer)
        # the supervisor's decision: at HOLD or worse the tendons hold, taut, whatever arm/cmd
        # says; so they do while it has said nothing fresh (fail closed)
        self.safety = SafetyGate(self, s.safety_deadline_s)
        self.every(1.0 / s.rate_hz, self.tick)
        self.every(1.0 / s.state_rate_hz, self.publish_state)
        self._rx_thread = self.spawn(self.rx_loop)

    # -- CAN ---------------------------------------------------------------------------------
    def send(self, i: int, name: str, **signals: float) -> None:
        self._send_frame(*self.cs.encode(self.settings.node_ids[i], name, **signals))

    def _send_frame(self, can_id: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError as e:
            self.health.count("can_tx_errors")
            self.health.set_fault("can_tx", True, str(e))

    def rx_loop(self) -> None:
        while not self.stopping.is_set():
            try:
                got = recv_frame(self.bus, self.cs, self.index)
            except can.CanError as e:
                self.health.set_fault("can_rx", True, str(e))
                time.sleep(0.05)
                continue
            except DecodeError:
                self.health.count("can_unknown_frames")
                continue
            if got is None:
                continue
            i, name, sig = got
            with self._lock:
                m = self.motors[i]
                if not m.update(name, sig) and name == "Get_Error":
                    m.error = int(sig["Active_Errors"])

    # -- commands ------------------------------------------------------------------------------
    def _validate(self, msg: arm_pb2.ArmCommand) -> str | None:
        want = self.model.n_q if msg.mode == arm_pb2.ArmCommand.STRAIN_RATE else self.n
        if msg.mode != arm_pb2.ArmCommand.HOLD and len(msg.values) != want:
            return f"expected {want} values for mode {msg.mode}, got {len(msg.values)}"
        if msg.mode == arm_pb2.ArmCommand.TENDON_TENSION and min(msg.values) < 0:
            return "tensions must be >= 0 N"
        return None

    def _rebase(self, held: np.ndarray) -> None:
        """Integrate STRAIN_RATE from where the arm is, continuing from the pulls ``held``."""
        self.q_cmd = self.q_est.copy()
        self.pull_offset = held - self.model.pulls(self.q_cmd)

    def _measured(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[MotorFeedback]]:
        with self._lock:
            ms = [MotorFeedback(**vars(m)) for m in self.motors]
        r = self.settings.spool_radius
        pos = np.array([m.pos if m.pos is not None else z for m, z in zip(ms, self.zero,
                                                                           strict=True)])
        pull = od.tendon_from_motor(1.0, r) * self.dirs * (pos - self.zero)
        vel = od.tendon_from_motor(1.0, r) * self.dirs * np.array([m.vel for m in ms])
        tension = self.dirs * np.array([m.torque for m in ms]) / r
        return pull, vel, tension, ms

    def _motor_faults(self, ms: list[MotorFeedback], now: float) -> int:
        bits = 0
        s = self.settings
        for i, m in enumerate(ms):
            # the details are formatted only for an active fault (a cleared one keeps none)
            self.health.set_fault(f"motor_error.{s.node_ids[i]}", m.error != 0,
                                  f"node {s.node_ids[i]}: {od.AxisError(m.error)!r}"
                                  if m.error else "")
            lost = m.hb_mono is None or now - m.hb_mono > s.heartbeat_timeout_s
            self.health.set_fault(f"heartbeat_lost.{s.node_ids[i]}", lost,
                                  f"node {s.node_ids[i]}: no heartbeat for "
                                  f"{s.heartbeat_timeout_s} s" if lost else "")
            bits |= (1 << i) if m.error else 0
            bits |= (1 << (8 + i)) if lost else 0
        return bits

    def _set_control_mode(self, i: int, mode: od.ControlMode, force: bool = False) -> None:
        if self.ctrl_mode[i] != mode or force:
            self.ctrl_mode[i] = int(mode)
            self.send(i, "Set_Controller_Mode", Control_Mode=int(mode),
                      Input_Mode=int(od.InputMode.PASSTHROUGH))

    def tick(self, now_ns: int) -> None:
        now = time.monotonic()
        pull, _, tension, ms = self._measured()
        if any(m.pos is None for m in ms):
            self.fault_bits = FAULT_DISABLED
            return  # no encoder estimates yet: nothing to command
        bits = self._motor_faults(ms, now)
        closed, newly = self._step_enable(ms, pull, now)
        mode, bits = self._gate(bits, closed, newly, now)
        msg = self.cmd.latest
        if mode == arm_pb2.ArmCommand.TENDON_TENSION and msg is not None:
            self.fault_bits = self._tension_tick(msg, pull, bits)
            self.prev_mode = mode
            return
        self.fault_bits = self._displacement_tick(mode, msg, pull, tension, closed, newly, bits)

    def _step_enable(self, ms: list[MotorFeedback], pull: np.ndarray, now: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Step each axis's closed-loop enabling: (closed, newly closed this tick), per axis."""
        if self.target is None:
            self.target = pull.copy()
        closed = np.array([self.enabler.step(i, m, now) for i, m in enumerate(ms)])
        newly = closed & ~np.array([e.closed for e in self.enabler.axes])
        for e, c in zip(self.enabler.axes, closed, strict=True):
            e.closed = bool(c)
        # an axis out of closed loop holds no target of its own: it follows the measured pull,
        # so nothing winds up while it enables, and the tick it enters closed loop holds
        self.target = np.where(closed & ~newly, self.target, pull)
        self.correction = np.where(closed & ~newly, self.correction, 0.0)
        return closed, newly

    def _gate(self, bits: int, closed: np.ndarray, newly: np.ndarray, now: float
              ) -> tuple[int, int]:
        """The mode this tick obeys and the fault bits: HOLD on a stale command, a safety HOLD
        (or worse, or none fresh), a motor fault or an axis not yet in closed loop."""
        s = self.settings
        enabled = bool(np.all(closed)) and not np.any(newly)
        stale = self.cmd.is_stale()  # also true before the first command: hold
        went_stale = stale and self.cmd.latest is not None
        self.health.set_fault("stale_command", went_stale,
                              f"arm/cmd older than {s.cmd_timeout_s} s")
        bits |= FAULT_STALE if went_stale else 0
        bits |= 0 if enabled else FAULT_DISABLED
        gate = self.safety.decide()
        safety = self.safety.sub.latest
        # only a fresh FAILSAFE Estops: a stale one is a HOLD like any stale state
        self._estop_on_failsafe(safety if gate.fresh else None, now)
        safe_hold = gate.level >= safety_pb2.SafetyState.HOLD
        self.health.set_fault("safety_hold", safe_hold, gate.reason or (
            ", ".join(safety.reasons) if safe_hold and safety else ""))
        bits |= FAULT_SAFETY if safe_hold else 0
        msg = self.cmd.latest
        mode = arm_pb2.ArmCommand.HOLD if (stale or safe_hold or msg is None or bits & 0xFFFF
                                           or not enabled) else msg.mode
        return mode, bits

    def _tension_tick(self, msg: arm_pb2.ArmCommand, pull: np.ndarray, bits: int) -> int:
        """TENDON_TENSION: torque control inside the travel, position control holding the limit
        outside it; returns the fault bits."""
        s, lim = self.settings, self.limits
        values = codec.decode_doubles(msg, "values", finite=False)  # the runtime checked them
        t_cmd = np.clip(values, lim.tension_min, lim.tension_max)
        out_of_travel = (pull < lim.travel_min) | (pull > lim.travel_max)
        bits |= FAULT_TENSION if np.any(t_cmd != values) else 0
        bits |= FAULT_TRAVEL if np.any(out_of_travel) else 0
        self.target = np.clip(pull, lim.travel_min, lim.travel_max)
        for i in range(self.n):
            if out_of_travel[i]:  # hold the limit in position control
                self._set_control_mode(i, od.ControlMode.POSITION_CONTROL)
                self._send_pos(i, self.target[i])
            else:
                self._set_control_mode(i, od.ControlMode.TORQUE_CONTROL)
                self.send(i, "Set_Input_Torque",
                          Input_Torque=float(self.dirs[i] * t_cmd[i] * s.spool_radius))
        return bits

    def _displacement_tick(self, mode: int, msg: arm_pb2.ArmCommand | None, pull: np.ndarray,
                           tension: np.ndarray, closed: np.ndarray, newly: np.ndarray,
                           bits: int) -> int:
        """TENDON_DISPLACEMENT, STRAIN_RATE or HOLD: a shaped pull target in position control,
        with the taut correction; returns the fault bits."""
        lim, dt = self.limits, 1.0 / self.settings.rate_hz
        if mode == arm_pb2.ArmCommand.TENDON_DISPLACEMENT and msg is not None:
            raw = codec.decode_doubles(msg, "values", finite=False)
        elif mode == arm_pb2.ArmCommand.STRAIN_RATE and msg is not None:
            if self.prev_mode != mode:
                self._rebase(self.target)
            q_dot = codec.decode_doubles(msg, "values", finite=False)
            if np.any(np.abs(q_dot[self.unactuated]) > 1e-12):
                self.health.count("unactuated_strain_rates")
            q_dot = np.where(self.unactuated, 0.0, q_dot)
            self.q_cmd = self.q_cmd + q_dot * dt
            raw = self.model.pulls(self.q_cmd) + self.pull_offset
        else:  # hold where they are; wind in (pay out) only past the tension band
            hold_lim = lim if self.cmd.latest is not None else self.preload
            delta = od.taut_correction_step(np.zeros(self.n), tension, hold_lim, dt)
            delta = np.where(closed & ~newly, delta, 0.0)  # an idle axis measures no tension
            raw = self.target + delta
            self.correction = np.zeros(self.n)  # folded into the held target
            active = delta != 0.0
        if mode in (arm_pb2.ArmCommand.TENDON_DISPLACEMENT, arm_pb2.ArmCommand.STRAIN_RATE):
            self.correction = od.taut_correction_step(self.correction, tension, lim, dt)
            active = np.abs(self.correction) > TENSION_ACTIVE_M
        bits |= FAULT_TENSION if np.any(active) else 0
        # an axis not (or only just) in closed loop stays at its measured pull, inside the travel
        free = ~closed | newly
        raw = np.where(free, np.clip(pull, lim.travel_min, lim.travel_max), raw)
        self.correction = np.where(free, 0.0, self.correction)
        shaped, travel_hit, _ = od.shape_displacement(raw + self.correction, self.target, lim, dt)
        shaped = np.where(free, pull, shaped)
        if mode == arm_pb2.ArmCommand.STRAIN_RATE and travel_hit:
            self._rebase(shaped)  # do not wind the integrator past the travel
        bits |= FAULT_TRAVEL if travel_hit else 0
        self.health.set_fault("travel_limit", travel_hit, "a tendon target hit the travel limit")
        self.target = shaped
        self.prev_mode = mode
        for i in range(self.n):
            if closed[i]:
                self._set_control_mode(i, od.ControlMode.POSITION_CONTROL)
                self._send_pos(i, shaped[i])
            elif self.enabler.axes[i].requested_at is not None:
                # feeds the watchdog while the drive enables; harmless: the measured position,
                # which the drive latches anyway on entering closed loop
                self._send_pos(i, pull[i])
        return bits

    def _estop_on_failsafe(self, safety: safety_pb2.SafetyState | None, now: float) -> None:
        """At FAILSAFE, Estop every node (repeated while it lasts): the drives disarm and latch
        ESTOP_REQUESTED, whatever this process does next."""
        if safety is None or safety.level < safety_pb2.SafetyState.FAILSAFE:
            self.estop_at = None
            return
        if self.estop_at is not None and now - self.estop_at < ESTOP_REPEAT_S:
            return
        if self.estop_at is None:
            log.warning("safety FAILSAFE: Estop to nodes %s", self.settings.node_ids)
            self.health.count("estops_sent")
        self.estop_at = now
        for i in range(self.n):
            self.send(i, "Estop")

    def _send_pos(self, i: int, pull: float) -> None:
        rev = self.zero[i] + self.dirs[i] * od.motor_from_tendon(pull, self.settings.spool_radius)
        self._send_frame(*self.cs.encode_input_pos(self.settings.node_ids[i], float(rev)))

    def publish_state(self, now_ns: int) -> None:
        pull, vel, tension, ms = self._measured()
        if any(m.pos is None for m in ms):
            return
        self.q_est, q_dot = self.model.estimate(self.q_est, pull, vel)  # one step per message
        self.pub.put(codec.arm_state(now_ns, self.q_est, q_dot, pull, vel, tension,
                                     self.fault_bits))

    def teardown(self) -> None:
        rx = getattr(self, "_rx_thread", None)
        if rx is not None and rx.is_alive():
            rx.join(timeout=1.0)  # stopping is set: it returns within one recv timeout
        bus = getattr(self, "bus", None)
        if bus is not None:
            bus.shutdown()


def load_zero(s: TendonsSettings) -> np.ndarray:
    """``zero_rev`` (rev) of ``s.calibration_file``, checked against the motors of ``s``."""
    from tdacm.calibration import tendons as tc

    assert s.calibration_file is not None
    try:
        cal = tc.from_yaml(Path(s.calibration_file).read_text())
    except OSError as e:
        raise ConfigError(f"tendons: calibration_file: {e}") from None
    mine = (list(s.node_ids), list(s.direction), s.spool_radius)
    theirs = (list(cal.node_ids), list(cal.direction), cal.spool_radius)
    if mine != theirs:
        raise ConfigError(f"tendons: calibration_file {s.calibration_file} is for node_ids, "
                          f"direction, spool_radius {theirs}, these settings are {mine}: "
                          f"re-run tdacm calibrate tendons")
    return np.asarray(cal.zero_rev, dtype=float)


def main(argv: list[str] | None = None) -> int:
    return run_service(TendonsService, argv)
