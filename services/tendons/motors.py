"""ODrive-protocol motor emulator core: a bank of axes on a :class:`SocketcandHub`.

Each axis answers CAN Simple commands (Set_Axis_State, Set_Controller_Mode, Set_Input_Pos/
Vel/Torque, Set_Limits, Set_Pos_Gain, Set_Vel_Gains, Estop, Clear_Errors, Reboot) and sends the
cyclic messages ODrive firmware 0.6 sends when their ``*_msg_rate_ms`` is set: Heartbeat,
Get_Encoder_Estimates, Get_Iq, Get_Torques and Get_Error. The physics is
:func:`tdacm.devices.odrive.axis_step` (cascaded loop, spool, tendon spring), or an external
tension per tendon (hardware in the loop).

Faults can be injected (config or :meth:`MotorBank.inject`): ``motor_error`` (the axis reports
the error bits in its heartbeat and drops to IDLE, as ODrive disarms), ``lost_heartbeat`` (the
axis stops sending heartbeats) and ``silent`` (the node leaves the bus).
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
from services.tendons.odrive_can import MAX_NODES, CanSimple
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
    watchdog_timeout_s: float = Field(0.0, ge=0)  # 0 = off (ODrive's default)
    faults: list[FaultSpec] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> MotorBankConfig:
        if len(set(self.node_ids)) != len(self.node_ids) or not all(
                0 <= n < MAX_NODES for n in self.node_ids):
            raise ConfigError(f"expected distinct node ids in 0..{MAX_NODES - 1}, "
                              f"got {self.node_ids}")
        return self


@dataclass
class _Axis:
    node: int
    sim: od.AxisSim = field(default_factory=od.AxisSim)
    cmd: od.AxisCommand = field(default_factory=od.AxisCommand)
    state: od.AxisState = od.AxisState.IDLE
    input_mode: od.InputMode = od.InputMode.PASSTHROUGH
    closed_loop_since: float | None = None
    last_input: float = 0.0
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
        self.axes = {n: _Axis(node=n, params=p) for n in self.config.node_ids}
        self._rx: deque[Frame] = deque(maxlen=4096)
        self._faults = list(self.config.faults)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._send = hub.attach(self._rx.append)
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
        """Tendon displacement of each axis (m, pull > 0), in ``node_ids`` order."""
        with self._lock:
            return [od.tendon_from_motor(a.sim.pos, self.tendon.spool_radius)
                    for a in self.axes.values()]

    def snapshot(self) -> dict[int, dict[str, float]]:
        with self._lock:
            return {n: {"pos": a.sim.pos, "vel": a.sim.vel, "state": int(a.state),
                        "error": int(a.sim.error), "torque": a.sim.torque_estimate,
                        "tension": self._tension(a)} for n, a in self.axes.items()}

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
            return od.tendon_tension(a.sim.pos, a.sim.vel, self.tendon)
        if a.external_pull is None:
            return max(0.0, a.external_tension)
        r = self.tendon.spool_radius
        stretch = od.tendon_from_motor(a.sim.pos, r) - a.external_pull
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

    def _handle(self, frame: Frame, now: float) -> None:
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
        a.last_input = now
        if name == "Set_Axis_State":
            req = int(s["Axis_Requested_State"])
            if req == od.AxisState.CLOSED_LOOP_CONTROL:
                if a.sim.error == od.AxisError.NONE:
                    a.state = od.AxisState.CLOSED_LOOP_CONTROL
                    a.closed_loop_since = now
                    # ODrive latches the current position as the setpoint on entering closed loop
                    a.cmd = od.AxisCommand(control_mode=a.cmd.control_mode, input_pos=a.sim.pos)
            elif req == od.AxisState.IDLE:
                a.state = od.AxisState.IDLE
                a.closed_loop_since = None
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
        elif name == "Clear_Errors":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel)
        elif name == "Reboot":
            a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel)
            a.state = od.AxisState.IDLE
            a.cmd = od.AxisCommand()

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
                         Procedure_Result=0, Trajectory_Done_Flag=1)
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
                self._handle(self._rx.popleft(), now)
            for a in self.axes.values():
                closed = a.state == od.AxisState.CLOSED_LOOP_CONTROL
                for f in list(self._faults):
                    if (f.node == a.node and closed and a.closed_loop_since is not None
                            and now - a.closed_loop_since >= f.after_closed_loop_s):
                        self._apply_fault(a, f)
                        self._faults.remove(f)
                        closed = a.state == od.AxisState.CLOSED_LOOP_CONTROL
                wd = self.config.watchdog_timeout_s
                if closed and wd > 0 and now - a.last_input > wd:
                    a.sim = od.AxisSim(pos=a.sim.pos, vel=a.sim.vel,
                                       error=a.sim.error | od.AxisError.WATCHDOG_TIMER_EXPIRED)
                    a.state = od.AxisState.IDLE
                    closed = False
                a.sim = od.axis_step(a.sim, a.cmd, closed, a.params, self.tendon, dt,
                                     None if a.external_tension is None else self._tension(a))
                if a.sim.error != od.AxisError.NONE and a.state != od.AxisState.IDLE:
                    a.state = od.AxisState.IDLE  # ODrive disarms on any axis error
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
