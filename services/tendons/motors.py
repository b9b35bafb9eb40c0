"""ODrive-protocol motor emulator core: a bank of axes on a :class:`SocketcandHub`.

Each axis answers CAN Simple commands (Set_Axis_State, Set_Controller_Mode, Set_Input_Pos/
Vel/Torque, Set_Limits, Set_Pos_Gain, Set_Vel_Gains, Estop, Clear_Errors, Reboot) and sends the
cyclic messages ODrive firmware 0.6 sends when their ``*_msg_rate_ms`` is set: Heartbeat,
Get_Encoder_Estimates, Get_Iq, Get_Torques and Get_Error. The physics is
:func:`tdacm.devices.odrive.axis_step` (cascaded loop, spool, tendon spring), or an external
tension per tendon (hardware in the loop). Either way a tendon cannot push: the spring model is
``T = k max(0, stretch)`` (:func:`tdacm.devices.odrive.tendon_tension`), slack below its knee,
and ``slack_m`` puts each node's knee where its loose cable ends (a lab's tendons are never cut
to the same length); the HIL tension is clipped at 0 the same way.

Faults can be injected (config or :meth:`MotorBank.inject`): ``motor_error`` (the axis reports
the error bits in its heartbeat and drops to IDLE, as ODrive disarms), ``lost_heartbeat`` (the
axis stops sending heartbeats) and ``silent`` (the node leaves the bus).

Enabling: a closed-loop request on an axis that has not been enabled since power-on takes
``enable_delay_s`` (start-up calibration: Axis_State FULL_CALIBRATION_SEQUENCE, Procedure_Result
BUSY, no torque), then enters closed loop latching the measured position as the set-point
(Procedure_Result SUCCESS). A node in ``enable_fail`` never enables: after the delay it returns
to IDLE with that Procedure_Result, on every request.

Watchdog, as the open ODrive firmware 0.5.x does it (``Firmware/communication/can/can_simple.cpp``
``CANSimple::do_command`` calls ``axis.watchdog_feed()`` for every frame addressed to the axis,
before looking at its command; ``Firmware/MotorControl/axis.cpp`` ``Axis::watchdog_check`` sets
``ERROR_WATCHDOG_TIMER_EXPIRED`` once it has not been fed for the timeout, and the axis
disarms): every frame to a node feeds it, and while the axis is in closed loop (or busy
enabling) with ``axis0.config.enable_watchdog`` set, ``axis0.config.watchdog_timeout`` s without
a frame set WATCHDOG_TIMER_EXPIRED (0x1000000, the 0.6.10 DBC's bit) and drop it to IDLE: no
torque, the spool is back-driven. The error latches until Clear_Errors. Both settings are
written and read over RxSdo (0x004; reads answered with TxSdo 0x005) at the ids of
:data:`services.tendons.odrive_can.EMULATOR_ENDPOINTS`; ``watchdog_timeout_s`` is their
power-on value (0 = off, ODrive's default).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from services.tendons.hub import Frame, SocketcandHub
from services.tendons.odrive_can import (
    EMULATOR_ENDPOINTS,
    ENABLE_WATCHDOG,
    MAX_NODES,
    SDO_READ,
    SDO_WRITE,
    WATCHDOG_TIMEOUT,
    CanSimple,
    load_endpoints,
)
from tdacm.devices import odrive as od
from tdacm.errors import ConfigError, DecodeError

log = logging.getLogger(__name__)

FaultKind = Literal["motor_error", "lost_heartbeat", "silent"]


class FaultSpec(BaseModel):
    """A fault that starts ``after_closed_loop_s`` after the axis entered closed loop."""

    model_config = ConfigDict(extra="forbid")
    node: int = Field(ge=0, lt=MAX_NODES)
    kind: FaultKind = "motor_error"
    after_closed_loop_s: float = Field(0.5, ge=0.0)
    error: int = Field(int(od.AxisError.DRV_FAULT), ge=1, lt=2**32)


class AxisConfig(BaseModel):
    """Controller gains and limits (ODrive units) and the tendon load of one axis."""

    model_config = ConfigDict(extra="forbid")
    pos_gain: float = Field(20.0, gt=0)
    vel_gain: float = Field(0.05, gt=0)
    vel_integrator_gain: float = Field(0.2, ge=0)
    vel_limit: float = Field(10.0, gt=0)
    torque_limit: float = Field(1.0, gt=0)
    torque_constant: float = Field(0.083, gt=0)
    inertia: float = Field(1e-4, gt=0)
    pos_min: float = -2.0
    pos_max: float = 2.0
    spool_radius: float = Field(0.01, gt=0)
    tendon_stiffness: float = Field(500.0, gt=0)
    tendon_damping: float = Field(5.0, ge=0)
    pretension: float = Field(2.0, ge=0)

    def axis_params(self) -> od.AxisParams:
        return od.AxisParams(
            pos_gain=self.pos_gain, vel_gain=self.vel_gain,
            vel_integrator_gain=self.vel_integrator_gain, vel_limit=self.vel_limit,
            torque_limit=self.torque_limit, torque_constant=self.torque_constant,
            inertia=self.inertia, pos_min=self.pos_min, pos_max=self.pos_max)

    def tendon_params(self) -> od.TendonParams:
        return od.TendonParams(spool_radius=self.spool_radius, stiffness=self.tendon_stiffness,
                               damping=self.tendon_damping, pretension=self.pretension)


class MotorBankConfig(BaseModel):
    """The emulated bus: node ids, cyclic message rates (Hz; 0 = off), physics rate."""

    model_config = ConfigDict(extra="forbid")
    node_ids: list[int] = Field(default_factory=lambda: [0, 1, 2, 3])
    axis: AxisConfig = Field(default_factory=AxisConfig)
    sim_rate_hz: float = Field(1000.0, gt=0, le=10000)
    heartbeat_rate_hz: float = Field(10.0, ge=0, le=500)
    encoder_rate_hz: float = Field(200.0, ge=0, le=500)
    iq_rate_hz: float = Field(20.0, ge=0, le=500)
    torques_rate_hz: float = Field(100.0, ge=0, le=500)
    error_rate_hz: float = Field(0.0, ge=0, le=500)
    watchdog_timeout_s: float = Field(0.0, ge=0)  # power-on value; 0 = off (ODrive's default)
    enable_delay_s: float = Field(0.0, ge=0, description="s: first closed-loop request of "
                                  "each axis (start-up calibration)")
    enable_fail: dict[int, int] = Field(
        default_factory=dict, description="node -> Procedure_Result: that axis never enables")
    faults: list[FaultSpec] = Field(default_factory=list)
    slack_m: dict[int, float] = Field(
        default_factory=dict, description="node -> m of loose cable the spool winds from motor "
        "position 0 before the tendon's pretension point (TendonParams.slack): where its "
        "slack-to-taut knee lies, the zero `tdacm calibrate tendons` finds")

    @model_validator(mode="after")
    def _check(self) -> MotorBankConfig:
        if len(set(self.node_ids)) != len(self.node_ids) or not all(
                0 <= n < MAX_NODES for n in self.node_ids):
            raise ConfigError(f"expected distinct node ids in 0..{MAX_NODES - 1}, "
                              f"got {self.node_ids}")
        for node, code in self.enable_fail.items():
            if node not in self.node_ids or code not in {int(r) for r in od.ProcedureResult} \
                    or code in (od.ProcedureResult.SUCCESS, od.ProcedureResult.BUSY):
                raise ConfigError(f"expected enable_fail of a node in {self.node_ids} with a "
                                  f"failing Procedure_Result (2..15), got {node}: {code}")
        if not set(self.slack_m) <= set(self.node_ids):
            raise ConfigError(f"expected slack_m of nodes in {self.node_ids}, got "
                              f"{sorted(self.slack_m)}")
        return self


@dataclass
class _Axis:
    node: int
    sim: od.AxisSim = field(default_factory=od.AxisSim)
    cmd: od.AxisCommand = field(default_factory=od.AxisCommand)
    state: od.AxisState = od.AxisState.IDLE
    input_mode: od.InputMode = od.InputMode.PASSTHROUGH
    closed_loop_since: float | None = None
    last_input: float = 0.0  # the watchdog's last feed (any frame to this node)
    procedure_result: od.ProcedureResult = od.ProcedureResult.SUCCESS
    enable_done_at: float | None = None  # a closed-loop request completes then
    calibrated: bool = False
    wd_enabled: bool = False
    wd_timeout: float = 0.0
    heartbeat_on: bool = True
    silent: bool = False
    external_tension: float | None = None
    external_pull: float | None = None  # m: the spool pull external_tension was computed at
    next_due: dict[str, float] = field(default_factory=dict)
    params: od.AxisParams = field(default_factory=od.AxisParams)


class MotorBank:
    """Axes ``config.node_ids`` on ``hub``; call :meth:`start` and :meth:`close`."""

    def __init__(self, hub: SocketcandHub, config: MotorBankConfig | None = None,
                 dbc: str | None = None) -> None:
        self.config = config or MotorBankConfig()
        self.can = CanSimple(dbc)
        self.hub = hub
        p = self.config.axis.axis_params()
        self.tendon = self.config.axis.tendon_params()
        # each axis its own tendon: the bank's spring, with that node's loose cable
        self.tendons = {n: _replace_tendon(self.tendon, slack=self.config.slack_m.get(n, 0.0))
                        for n in self.config.node_ids}
        wd = self.config.watchdog_timeout_s
        self.axes = {n: _Axis(node=n, params=p, wd_enabled=wd > 0, wd_timeout=wd)
                     for n in self.config.node_ids}
        self.endpoints = {e.id: e for e in load_endpoints(EMULATOR_ENDPOINTS).values()}
        # with its arrival time (monotonic s): the watchdog runs on the wall clock, as a drive's
        # does, not on the physics clock, which lags and skips on a loaded host
        self._rx: deque[tuple[Frame, float]] = deque(maxlen=4096)
        self._faults = list(self.config.faults)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._send = hub.attach(lambda f: self._rx.append((f, time.monotonic())))
        self.decode_errors = 0
        self.rx_frames = 0
        self.tx_frames = 0
        self._rates = {
            "Heartbeat": self.config.heartbeat_rate_hz,
            "Get_Encoder_Estimates": self.config.encoder_rate_hz,
            "Get_Iq": self.config.iq_rate_hz,
            "Get_Torques": self.config.torques_rate_hz,
            "Get_Error": self.config.error_rate_hz,
        }

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> MotorBank:
        self._thread = threading.Thread(target=self._run, name="odrive-bank", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # -- state access (thread-safe) ----------------------------------------------------------
    def tendon_displacements(self) -> list[float]:
        """Tendon displacement of each axis (m, pull > 0), in ``node_ids`` order: the spool's
        pull less the node's loose cable (``slack_m``), what reaches the arm."""
        with self._lock:
            return [od.tendon_from_motor(a.sim.pos, self.tendon.spool_radius)
                    - self.tendons[n].slack for n, a in self.axes.items()]

    def snapshot(self) -> dict[int, dict[str, float]]:
        with self._lock:
            return {n: {"pos": a.sim.pos, "vel": a.sim.vel, "state": int(a.state),
                        "error": int(a.sim.error), "torque": a.sim.torque_estimate,
                        "tension": self._tension(a), "watchdog_timeout": a.wd_timeout,
                        "watchdog_enabled": float(a.wd_enabled),
                        "procedure_result": int(a.procedure_result)}
                    for n, a in self.axes.items()}

    def set_external_load(self, tensions: list[float] | None,
                          pulls: list[float] | None = None) -> None:
        """Tendon tensions (N) from a simulator, ``node_ids`` order; ``None`` -> spring model.

        With ``pulls`` (m, the spool pulls the simulator computed those tensions at), each axis
        sees ``max(0, T + k_t (pull - pull_sim) + c_t pull_rate)``: the tendon's stretch since
        the simulator's sample is felt here at the physics rate (``axis.tendon_stiffness`` and
        ``axis.tendon_damping``, set them to the simulator's tendon), not one bus round trip
        later, so a back-driven spool slackens its tendon and stops, and the position loop
        against a stiff tendon stays as stable as against the spring model.
        """
        with self._lock:
            for i, a in enumerate(self.axes.values()):
                a.external_tension = None if tensions is None else float(tensions[i])
                a.external_pull = None if tensions is None or pulls is None else float(pulls[i])

    def inject(self, node: int, kind: FaultKind, error: int = int(od.AxisError.DRV_FAULT)) -> None:
        with self._lock:
            self._apply_fault(self.axes[node], FaultSpec(node=node, kind=kind, error=error))

    # -- internals ---------------------------------------------------------------------------
    def _tension(self, a: _Axis) -> float:
        if a.external_tension is None:
            return od.tendon_tension(a.sim.pos, a.sim.vel, self.tendons[a.node])
        if a.external_pull is None:
            return max(0.0, a.external_tension)
        r = self.tendon.spool_radius
        # external_pull is a published displacement: net of the loose cable, as here
        stretch = od.tendon_from_motor(a.sim.pos, r) - self.tendons[a.node].slack \
            - a.external_pull
        return max(0.0, a.external_tension + self.tendon.stiffness * stretch
                   + self.tendon.damping * od.tendon_from_motor(a.sim.vel, r))

    def _apply_fault(self, a: _Axis, f: FaultSpec) -> None:
        log.warning("injecting %s on node %d", f.kind, a.node)
        if f.kind == "motor_error":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel,
                               error=a.sim.error | od.AxisError(f.error))
            a.state = od.AxisState.IDLE
        elif f.kind == "lost_heartbeat":
            a.heartbeat_on = False
        else:
            a.silent = True

    def _tx(self, node: int, name: str, **signals: float) -> None:
        can_id, data = self.can.encode(node, name, **signals)
        self._send(Frame(can_id=can_id, data=data))
        self.tx_frames += 1

    def _handle(self, frame: Frame, now: float, arrived: float) -> None:
        if frame.extended:
            return
        try:
            node, name, s = self.can.decode(frame.can_id, frame.data)
        except DecodeError:
            self.decode_errors += 1
            return
        a = self.axes.get(node)
        if a is None or a.silent:
            return
        self.rx_frames += 1
        a.last_input = arrived  # CANSimple::do_command: every frame to the axis feeds its watchdog
        if name == "Set_Axis_State":
            req = int(s["Axis_Requested_State"])
            if req == od.AxisState.CLOSED_LOOP_CONTROL:
                if a.sim.error != od.AxisError.NONE:
                    a.procedure_result = od.ProcedureResult.DISARMED
                elif a.state != od.AxisState.CLOSED_LOOP_CONTROL and a.enable_done_at is None:
                    delay = 0.0 if a.calibrated else self.config.enable_delay_s
                    if delay > 0 or a.node in self.config.enable_fail:
                        a.state = od.AxisState.FULL_CALIBRATION_SEQUENCE
                        a.procedure_result = od.ProcedureResult.BUSY
                        a.enable_done_at = now + delay
                    else:
                        self._enter_closed_loop(a, now)
            elif req == od.AxisState.IDLE:
                if a.enable_done_at is not None:
                    a.procedure_result = od.ProcedureResult.CANCELLED
                a.state = od.AxisState.IDLE
                a.closed_loop_since = None
                a.enable_done_at = None
        elif name == "RxSdo":
            self._sdo(a, s)
        elif name == "Set_Controller_Mode":
            try:
                a.cmd = od.AxisCommand(control_mode=od.ControlMode(int(s["Control_Mode"])),
                                       input_pos=a.sim.pos)
                a.input_mode = od.InputMode(int(s["Input_Mode"]))
            except ValueError:
                self.decode_errors += 1
        elif name == "Set_Input_Pos":
            a.cmd = od.AxisCommand(a.cmd.control_mode, float(s["Input_Pos"]),
                                   float(s["Vel_FF"]), float(s["Torque_FF"]))
        elif name == "Set_Input_Vel":
            a.cmd = od.AxisCommand(a.cmd.control_mode, a.cmd.input_pos,
                                   float(s["Input_Vel"]), float(s["Input_Torque_FF"]))
        elif name == "Set_Input_Torque":
            a.cmd = od.AxisCommand(a.cmd.control_mode, a.cmd.input_pos, a.cmd.input_vel,
                                   float(s["Input_Torque"]))
        elif name == "Set_Limits":
            a.params = _replace(a.params, vel_limit=float(s["Velocity_Limit"]),
                                torque_limit=float(s["Current_Limit"]) * a.params.torque_constant)
        elif name == "Set_Pos_Gain":
            a.params = _replace(a.params, pos_gain=float(s["Pos_Gain"]))
        elif name == "Set_Vel_Gains":
            a.params = _replace(a.params, vel_gain=float(s["Vel_Gain"]),
                                vel_integrator_gain=float(s["Vel_Integrator_Gain"]))
        elif name == "Estop":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel,
                               error=a.sim.error | od.AxisError.ESTOP_REQUESTED)
            a.state = od.AxisState.IDLE
            a.enable_done_at = None
        elif name == "Clear_Errors":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel)
        elif name == "Reboot":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel)
            a.state = od.AxisState.IDLE
            a.cmd = od.AxisCommand()

    def _enter_closed_loop(self, a: _Axis, now: float) -> None:
        a.state = od.AxisState.CLOSED_LOOP_CONTROL
        a.closed_loop_since = now
        a.calibrated = True
        a.enable_done_at = None
        a.procedure_result = od.ProcedureResult.SUCCESS
        # ODrive latches the current position as the setpoint on entering closed loop
        a.cmd = od.AxisCommand(control_mode=a.cmd.control_mode, input_pos=a.sim.pos)

    def _finish_enable(self, a: _Axis, now: float) -> None:
        fail = self.config.enable_fail.get(a.node)
        if fail is None:
            self._enter_closed_loop(a, now)
            return
        a.state = od.AxisState.IDLE
        a.enable_done_at = None
        a.procedure_result = od.ProcedureResult(fail)

    def _sdo(self, a: _Axis, s: dict[str, float]) -> None:
        """RxSdo: write or read an endpoint; a read is answered with TxSdo (same id, value)."""
        ep = self.endpoints.get(int(s["Endpoint_ID"]))
        if ep is None:
            self.decode_errors += 1
            return
        if int(s["Opcode"]) == SDO_WRITE:
            value = ep.from_raw(int(s["Value"]))
            if ep.path == WATCHDOG_TIMEOUT:
                a.wd_timeout = max(0.0, value)
            elif ep.path == ENABLE_WATCHDOG:
                a.wd_enabled = bool(value)
        elif int(s["Opcode"]) == SDO_READ:
            value = a.wd_timeout if ep.path == WATCHDOG_TIMEOUT else float(a.wd_enabled)
            self._tx(a.node, "TxSdo", Reserved0=0, Endpoint_ID=ep.id, Reserved1=0,
                     Value=ep.to_raw(value))

    def _emit(self, a: _Axis, now: float) -> None:
        if a.silent:
            return
        for name, rate in self._rates.items():
            if rate <= 0 or (name == "Heartbeat" and not a.heartbeat_on):
                continue
            due = a.next_due.get(name, now)
            if now < due:
                continue
            a.next_due[name] = max(due + 1.0 / rate, now)
            sim = a.sim
            if name == "Heartbeat":
                self._tx(a.node, name, Axis_Error=int(sim.error), Axis_State=int(a.state),
                         Procedure_Result=int(a.procedure_result), Trajectory_Done_Flag=1)
            elif name == "Get_Encoder_Estimates":
                self._tx(a.node, name, Pos_Estimate=sim.pos, Vel_Estimate=sim.vel)
            elif name == "Get_Iq":
                iq = sim.torque_target / a.params.torque_constant
                self._tx(a.node, name, Iq_Setpoint=iq, Iq_Measured=iq)
            elif name == "Get_Torques":
                self._tx(a.node, name, Torque_Target=sim.torque_target,
                         Torque_Estimate=sim.torque_estimate)
            else:
                self._tx(a.node, name, Active_Errors=int(sim.error),
                         Disarm_Reason=int(sim.error))

    def _tick(self, now: float, dt: float) -> None:
        with self._lock:
            while self._rx:
                frame, arrived = self._rx.popleft()
                self._handle(frame, now, arrived)
            wall = time.monotonic()
            for a in self.axes.values():
                if a.enable_done_at is not None and now >= a.enable_done_at:
                    self._finish_enable(a, now)
                closed = a.state == od.AxisState.CLOSED_LOOP_CONTROL
                for f in list(self._faults):
                    if (f.node == a.node and closed and a.closed_loop_since is not None
                            and now - a.closed_loop_since >= f.after_closed_loop_s):
                        self._apply_fault(a, f)
                        self._faults.remove(f)
                        closed = a.state == od.AxisState.CLOSED_LOOP_CONTROL
                armed = closed or a.enable_done_at is not None
                if armed and a.wd_enabled and a.wd_timeout > 0 \
                        and wall - a.last_input > a.wd_timeout:
                    log.warning("node %d: watchdog expired (%.3f s without a frame)", a.node,
                                wall - a.last_input)
                    a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel,
                                       error=a.sim.error | od.AxisError.WATCHDOG_TIMER_EXPIRED)
                    a.state = od.AxisState.IDLE
                    a.enable_done_at = None
                    a.closed_loop_since = None
                    closed = False
                a.sim = od.axis_step(a.sim, a.cmd, closed, a.params, self.tendons[a.node], dt,
                                     None if a.external_tension is None else self._tension(a))
                if a.sim.error != od.AxisError.NONE and a.state != od.AxisState.IDLE:
                    a.state = od.AxisState.IDLE  # ODrive disarms on any axis error
                    a.enable_done_at = None
                self._emit(a, now)

    def _run(self) -> None:
        dt = 1.0 / self.config.sim_rate_hz
        t_sim = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            steps = 0
            while t_sim + dt <= now and steps < 50:
                t_sim += dt
                self._tick(t_sim, dt)
                steps += 1
            if now - t_sim > 0.05:  # fell far behind (loaded machine): drop the backlog
                t_sim = now
            time.sleep(max(0.0, t_sim + dt - time.monotonic()))


def _replace(p: od.AxisParams, **kw: float) -> od.AxisParams:
    from dataclasses import replace
    return replace(p, **kw)


def _replace_tendon(t: od.TendonParams, **kw: float) -> od.TendonParams:
    from dataclasses import replace
    return replace(t, **kw)
