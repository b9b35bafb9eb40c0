"""Enabling the tendon drives, axis by axis, for the tendons service (services/tendons/service.py,
whose docstring gives the sequence): the ODrive watchdog written over RxSdo and read back
(TxSdo) before anything else, then the closed-loop request, judged by the heartbeat's
Axis_State and Procedure_Result, retried with a doubling backoff (``od.enable_backoff_s``) and
given up and reported (``axis_not_enabled.<node>``) after ``enable_retries``; a watchdog trip
left by a previous run is cleared once."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from services.runtime.health import Health
from services.tendons.odrive_can import (
    ENABLE_WATCHDOG,
    SDO_READ,
    SDO_WRITE,
    WATCHDOG_TIMEOUT,
    Endpoint,
    load_endpoints,
)
from tdacm.devices import odrive as od

if TYPE_CHECKING:
    from services.tendons.service import TendonsSettings

log = logging.getLogger("tendons")

SDO_RETRY_S = 0.5  # watchdog writes + read-back, resent until the drive echoes them
SDO_FAULT_AFTER_S = 2.0  # ... and reported (watchdog_unconfirmed.<node>) after this long


@dataclass
class MotorFeedback:
    """Feedback of one axis, written by the CAN thread (under the service's lock)."""

    pos: float | None = None
    vel: float = 0.0
    torque: float = 0.0
    error: int = 0
    state: int = 0
    procedure_result: int = 0
    hb_mono: float | None = None
    sdo: dict[int, int] = field(default_factory=dict)  # endpoint id -> last TxSdo value

    def update(self, name: str, sig: dict[str, Any]) -> bool:
        """Take a decoded CAN Simple feedback frame (Heartbeat, TxSdo, Get_Encoder_Estimates,
        Get_Torques; rev, rev/s, N m); False, and nothing changed, for any other message."""
        if name == "Heartbeat":
            self.error, self.state = int(sig["Axis_Error"]), int(sig["Axis_State"])
            self.procedure_result = int(sig["Procedure_Result"])
            self.hb_mono = time.monotonic()
        elif name == "TxSdo":
            self.sdo[int(sig["Endpoint_ID"])] = int(sig["Value"])
        elif name == "Get_Encoder_Estimates":
            self.pos, self.vel = float(sig["Pos_Estimate"]), float(sig["Vel_Estimate"])
        elif name == "Get_Torques":
            self.torque = float(sig["Torque_Estimate"])
        else:
            return False
        return True


@dataclass
class AxisEnabling:
    """The enable sequence of one axis (service thread only)."""

    wd_ok: bool = False
    wd_sent: float | None = None
    wd_first: float | None = None
    cleared: bool = False
    requested_at: float | None = None
    failures: int = 0
    next_try: float = 0.0
    gave_up: bool = False
    closed: bool = False


class AxisEnabler:
    """The enable sequence of every axis (service thread only): ``step`` once a tick per axis.
    ``send(i, name, **signals)`` sends a CAN Simple frame to axis i; ``set_control_mode(i,
    mode, force)`` sets its controller mode (the service remembers the mode it last sent)."""

    def __init__(self, settings: TendonsSettings, health: Health,
                 send: Callable[..., None],
                 set_control_mode: Callable[[int, od.ControlMode, bool], None]) -> None:
        s = self.settings = settings
        self.health = health
        self.send = send
        self.set_control_mode = set_control_mode
        self.axes = [AxisEnabling() for _ in s.node_ids]
        self.endpoints: dict[str, Endpoint] = {}
        if s.watchdog_timeout_s > 0 and s.endpoints_json is not None:
            self.endpoints = load_endpoints(s.endpoints_json)
        else:
            log.warning("watchdog_timeout_s=0: the drives' watchdogs are left as configured; "
                        "if this service dies the motors keep their last set-point")

    def configure_watchdog(self, i: int, m: MotorFeedback, e: AxisEnabling,
                           now: float) -> None:
        """Write the watchdog timeout and enable over RxSdo, read both back; resent until the
        drive echoes what was written (the axis is not enabled before: fail closed)."""
        s = self.settings
        if e.wd_ok:
            return
        if s.watchdog_timeout_s <= 0:
            e.wd_ok = True
            return
        t_ep, en_ep = self.endpoints[WATCHDOG_TIMEOUT], self.endpoints[ENABLE_WATCHDOG]
        node = s.node_ids[i]
        t_raw, en_raw = m.sdo.get(t_ep.id), m.sdo.get(en_ep.id)
        if t_raw is not None and en_raw is not None \
                and abs(t_ep.from_raw(t_raw) - s.watchdog_timeout_s) <= 1e-6 \
                and en_ep.from_raw(en_raw) == 1.0:
            e.wd_ok = True
            self.health.set_fault(f"watchdog_unconfirmed.{node}", False)
            log.info("node %d: watchdog %.3f s enabled", node, s.watchdog_timeout_s)
            return
        if e.wd_sent is not None and now - e.wd_sent < SDO_RETRY_S:
            return
        e.wd_first = now if e.wd_first is None else e.wd_first
        if now - e.wd_first >= SDO_FAULT_AFTER_S:
            self.health.set_fault(f"watchdog_unconfirmed.{node}", True,
                                  f"node {node}: {WATCHDOG_TIMEOUT} / {ENABLE_WATCHDOG} not read "
                                  f"back as written (endpoint ids {t_ep.id}, {en_ep.id})")
        e.wd_sent = now
        for ep, value in ((t_ep, s.watchdog_timeout_s), (en_ep, 1.0)):
            self.send(i, "RxSdo", Opcode=SDO_WRITE, Endpoint_ID=ep.id, Reserved=0,
                      Value=ep.to_raw(value))
        for ep in (t_ep, en_ep):
            self.send(i, "RxSdo", Opcode=SDO_READ, Endpoint_ID=ep.id, Reserved=0, Value=0)

    def step(self, i: int, m: MotorFeedback, now: float) -> bool:
        """Advance axis i's enable sequence; True when it is in closed loop."""
        s, e = self.settings, self.axes[i]
        node = s.node_ids[i]
        if m.hb_mono is None:
            return False
        if not e.cleared:  # a watchdog trip of a previous run of this service: its cause is gone
            e.cleared = True
            if m.error == od.AxisError.WATCHDOG_TIMER_EXPIRED:
                log.info("node %d: clearing the watchdog error of a previous run", node)
                self.send(i, "Clear_Errors", Identify=0)
                return False
        # also on a drive found in closed loop (left so by a run without the watchdog)
        self.configure_watchdog(i, m, e, now)
        if m.state == od.AxisState.CLOSED_LOOP_CONTROL:
            if e.failures:
                self.health.set_fault(f"axis_not_enabled.{node}", False)
            e.requested_at, e.failures, e.gave_up = None, 0, False
            return True
        if not (s.auto_enable and e.wd_ok) or m.error or m.pos is None or e.gave_up:
            return False
        if e.requested_at is None:
            if now >= e.next_try:
                self.set_control_mode(i, od.ControlMode.POSITION_CONTROL, True)
                self.send(i, "Set_Axis_State",
                          Axis_Requested_State=int(od.AxisState.CLOSED_LOOP_CONTROL))
                e.requested_at = now
            return False
        # judge only heartbeats sent well after the request (an older one has the old result)
        settle = max(0.25, 2.5 / max(s.feedback_rates_hz.get("heartbeat", 10.0), 1e-3))
        busy = m.procedure_result == od.ProcedureResult.BUSY or m.state not in (
            od.AxisState.IDLE, od.AxisState.UNDEFINED)
        refused = m.hb_mono - e.requested_at > settle and not busy
        timed_out = now - e.requested_at > s.enable_timeout_s
        if not (refused or timed_out):
            return False
        if busy:  # stuck in a procedure: cancel it before trying again
            self.send(i, "Set_Axis_State", Axis_Requested_State=int(od.AxisState.IDLE))
        e.failures += 1
        e.requested_at = None
        e.gave_up = e.failures >= s.enable_retries
        backoff = od.enable_backoff_s(e.failures - 1)
        e.next_try = now + backoff
        why = (f"Procedure_Result {od.procedure_result_name(m.procedure_result)}" if refused
               else f"no closed loop within {s.enable_timeout_s} s")
        detail = (f"node {node}: closed loop refused ({why}), request {e.failures} of "
                  f"{s.enable_retries}" + (": given up" if e.gave_up
                                           else f", next in {backoff:.1f} s"))
        self.health.set_fault(f"axis_not_enabled.{node}", True, detail)
        log.warning(detail)
        return False
