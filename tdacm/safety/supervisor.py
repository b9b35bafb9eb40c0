"""The safety supervisor: staleness, value checks, latching and the ordered safe state.

Pure and deterministic, driven by message stamps and a caller's clock: the rules are in the
:mod:`tdacm.safety` package docstring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tdacm.buckling import BucklingGuard
from tdacm.safety.params import (
    GONE_NOTE,
    LINES,
    MAX_REASONS,
    RESTARTED,
    VEHICLE,
    WRENCH,
    Decision,
    Level,
    SafetyParams,
)


@dataclass
class _Input:
    stamp_ns: int
    rx_mono_ns: int


def _finite(values: Sequence[float] | np.ndarray) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))


class SafetySupervisor:
    """Latched safety decisions from timed samples (module doc). Not thread-safe: one caller.

    Feed ``on_wrench``/``on_lines``/``on_vehicle``/``on_estop``/``on_liveliness``/``on_health``/
    ``on_plane``; call ``evaluate(now_ns, mono_ns)`` often (every few ms); ``reset`` on the
    operator's word. ``now_ns`` is only used to stamp ``since_ns``.
    """

    def __init__(self, params: SafetyParams | None = None) -> None:
        self.p = params or SafetyParams()
        self._inputs: dict[str, _Input] = {}
        self._immediate: dict[str, str] = {}  # condition key -> reason, set by samples
        self._alive: set[str] = set()
        self._seen_services: set[str] = set()
        self._faults: dict[tuple[str, str], str] = {}
        self._held: dict[str, str] = {}  # condition key -> reason, while the caller says so
        self._estop = ""
        self._force_N = 0.0
        self._in_contact = False
        self._link_ok = True
        self._normal_w = np.asarray(self.p.wall_normal_w, float) / np.linalg.norm(
            self.p.wall_normal_w)
        self._p_uav: np.ndarray | None = None
        self._plane: tuple[float, float, float, float] | None = None
        self.level = Level.HOLD
        self.latched = False
        self.armed = False
        self._steady_since_mono: int | None = None  # start-up: all there, nothing active, since
        self._reasons: dict[str, str] = {}  # condition key -> first reason text (latched)
        self._since_ns = 0
        self._retreat_since_mono: int | None = None
        self._wrench_rx_after_retreat = False
        self._operator_rx_mono: int | None = None  # last ground heartbeat, supervisor time
        self._partition_since_mono: int | None = None
        self._partition_retreated = False
        self._buckling = None if self.p.buckling is None else BucklingGuard(self.p.buckling)
        self._buckling_ref: str | None = None  # the refused reference, while it lasts
        # per-sample constants, once (on_wrench runs at the sensor's 1 kHz)
        axis = self.p.contact_axis_ft
        self._axis = None if axis is None else np.asarray(axis, dtype=float)
        self._jump_ns = int(self.p.clock_jump_s * 1e9)

    # ------------------------------------------------------------------ inputs
    def _stamp(self, topic: str, stamp_ns: int, mono_ns: int) -> None:
        """Accept a valid sample's stamp, flagging clock jumps against the other inputs."""
        prev = self._inputs.get(topic)
        jump = self._jump_ns
        dom = self._domain(topic)
        others = [i.stamp_ns for t, i in self._inputs.items()
                  if t != topic and self._domain(t) == dom]
        if prev is not None and stamp_ns < prev.stamp_ns - jump:
            self._immediate[f"jump:{topic}"] = (
                f"clock jump: {topic} stamp went back {(prev.stamp_ns - stamp_ns) * 1e-9:.3f} s")
        elif others and stamp_ns > max(others) + jump:
            self._immediate[f"jump:{topic}"] = (
                f"clock jump: {topic} stamp {(stamp_ns - max(others)) * 1e-9:.3f} s ahead of "
                "the other inputs")
        if prev is not None and stamp_ns < prev.stamp_ns:
            return  # out of order (or backwards): keep the newer stamp; a jump is flagged above
        self._inputs[topic] = _Input(stamp_ns, mono_ns)

    def _domain(self, topic: str) -> str:
        return self.p.clock_domains.get(topic, "run")

    def on_wrench(self, stamp_ns: int, mono_ns: int, F: Sequence[float] | np.ndarray,
                  status_error: str = "") -> None:
        """``force/wrench``: F = [torque (3) N m; force (3) N]; status_error = decoded device
        error ("" if healthy)."""
        F = np.asarray(F, dtype=float).reshape(-1)
        # the checks on plain floats: numpy's per-call cost on six values is most of a sample
        vals = F.tolist()
        if F.shape != (6,) or not all(map(math.isfinite, vals)):
            self._immediate["invalid:wrench"] = f"invalid {WRENCH}: {vals}"
            return
        fr, tr = self.p.force_range_N, self.p.torque_range_Nm
        if max(abs(vals[3]), abs(vals[4]), abs(vals[5])) > fr or max(
                abs(vals[0]), abs(vals[1]), abs(vals[2])) > tr:
            self._immediate["range:wrench"] = f"{WRENCH} out of range: {np.round(F, 3).tolist()}"
            return
        if status_error:
            self._immediate["status:wrench"] = f"{WRENCH} device error: {status_error}"
        self._stamp(WRENCH, stamp_ns, mono_ns)
        axis = self._axis
        self._force_N = (float(np.linalg.norm(F[3:])) if axis is None
                         else float(np.dot(axis, F[3:])))
        self._in_contact = self._force_N > self.p.contact_threshold_N
        if self._retreat_since_mono is not None and mono_ns >= self._retreat_since_mono:
            self._wrench_rx_after_retreat = True
        if self._force_N > self.p.force_limit_N:
            self._immediate["force_limit"] = (
                f"contact force {self._force_N:.2f} N > limit {self.p.force_limit_N:.2f} N")
        if self._buckling is not None and (why := self._buckling.force(self._force_N)):
            self._immediate.setdefault("buckling", why)

    def on_lines(self, stamp_ns: int, mono_ns: int, s: Sequence[float] | np.ndarray) -> None:
        """``vision/lines``: s = [theta_1, rho_1, ...] (rad, normalised)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        if s.size % 2 or not _finite(s):
            self._immediate["invalid:lines"] = f"invalid {LINES}: {s.size} values, finite " \
                                               f"{_finite(s)}"
            return
        if s.size and (np.abs(s[1::2]) > self.p.rho_range).any():
            self._immediate["range:lines"] = f"{LINES} rho out of range: {s[1::2].tolist()}"
            return
        self._stamp(LINES, stamp_ns, mono_ns)

    def on_vehicle(self, stamp_ns: int, mono_ns: int, p_w: Sequence[float] | np.ndarray,
                   v_w: Sequence[float] | np.ndarray, link_ok: bool,
                   yaw_rate: float | None = None) -> None:
        """``vehicle/state``: position and velocity in world (m, m/s), companion link flag;
        ``yaw_rate`` (rad/s about world z) for the buckling guard (None: not given)."""
        p, v = np.asarray(p_w, float).reshape(-1), np.asarray(v_w, float).reshape(-1)
        if p.shape != (3,) or v.shape != (3,) or not (_finite(p) and _finite(v)):
            self._immediate["invalid:vehicle"] = f"invalid {VEHICLE}: p {p.tolist()} v {v.tolist()}"
            return
        if float(np.linalg.norm(v)) > self.p.speed_range:
            self._immediate["range:vehicle"] = (
                f"{VEHICLE} speed {np.linalg.norm(v):.2f} m/s > {self.p.speed_range} m/s")
        lo, hi = np.asarray(self.p.geofence_min), np.asarray(self.p.geofence_max)
        if (p < lo).any() or (p > hi).any():
            self._immediate["geofence"] = (
                f"geofence: UAV at {np.round(p, 3).tolist()} outside {lo.tolist()}..{hi.tolist()}")
        self._link_ok = bool(link_ok)
        self._p_uav = p
        self._stamp(VEHICLE, stamp_ns, mono_ns)
        if (self._buckling is not None and yaw_rate is not None and math.isfinite(yaw_rate)
                and (why := self._buckling.yaw_rate(stamp_ns, yaw_rate))):
            self._immediate.setdefault("buckling", why)

    def on_arm(self, stamp_ns: int, q_dot: Sequence[float] | np.ndarray) -> None:
        """``arm/state``: the strain rates (basis coordinates, 1/(m s) or 1/s), for the buckling
        guard. Not a watched input (no staleness here): non-finite rates are a bad sample."""
        if self._buckling is None:
            return
        qd = np.asarray(q_dot, dtype=float).reshape(-1)
        if not _finite(qd):
            self._immediate["invalid:arm"] = f"invalid arm/state q_dot: {qd.tolist()}"
            return
        if why := self._buckling.strain_rates(stamp_ns, qd):
            self._immediate.setdefault("buckling", why)

    def on_reference_force(self, f_dn: float) -> None:
        """``controller/reference.f_dn`` (N): a set-point past the buckling guard's margin is a
        trip condition while the reference asks for it (refused before the push builds)."""
        if self._buckling is None:
            return
        f = float(f_dn)
        self._buckling_ref = (f"invalid reference f_dn {f}" if not math.isfinite(f)
                              else self._buckling.reference(f))

    def on_estop(self, engaged: bool, reason: str = "", source: str = "") -> None:
        """``safety/estop``: engaged trips at once; disengaging does not reset."""
        if engaged:
            self._estop = f"e-stop by {source or 'operator'}" + (f": {reason}" if reason else "")
            self._immediate["estop"] = self._estop
        else:
            self._estop = ""

    def on_operator_heartbeat(self, mono_ns: int) -> None:
        """The ground station's heartbeat came (receipt time: its own stamps are another
        machine's clock)."""
        self._operator_rx_mono = mono_ns

    def on_liveliness(self, instance: str, alive: bool) -> None:
        """A ``tdacm/<robot>/@live/<instance>`` token appeared (alive) or went away."""
        if alive:
            self._alive.add(instance)
            self._seen_services.add(instance)
        else:
            self._alive.discard(instance)

    def on_health(self, service: str, faults: Sequence[tuple[str, bool, str]]) -> None:
        """``health/<service>`` faults as (name, active, detail); ``trip_faults`` trip.

        A health message lists every fault its process has raised, so it is the whole truth
        about that service now: a trip fault it does not list as active is cleared (a restarted
        service's first health clears what its previous run left). A service that is gone
        sends no health, so its faults stay (:meth:`reset`'s ``acknowledge_gone``)."""
        now = {name: detail for name, active, detail in faults
               if active and name in self.p.trip_faults}
        for k in [k for k in self._faults if k[0] == service and k[1] not in now]:
            del self._faults[k]
        for name, detail in now.items():
            self._faults[(service, name)] = (f"{service} fault {name}"
                                             + (f": {detail}" if detail else ""))

    def on_plane(self, plane_w: Sequence[float]) -> None:
        """Target wall plane (a, b, c, d) in world (``controller/reference.plane``)."""
        pl = tuple(float(x) for x in plane_w)
        if len(pl) == 4 and _finite(pl) and np.linalg.norm(pl[:3]) > 0:
            self._plane = (pl[0], pl[1], pl[2], pl[3])

    def hold_condition(self, key: str, reason: str | None) -> None:
        """An external trip condition that stays active until the caller clears it (``reason``
        None), e.g. a stuck-at input (:mod:`tdacm.guards`): a reset is refused while it is
        active."""
        if reason is None:
            self._held.pop(key, None)
        else:
            self._held[key] = reason

    def flag(self, key: str, reason: str) -> None:
        """An external one-shot trip condition (e.g. malformed samples counted by the runtime);
        it stays until the operator's reset."""
        self._immediate[key] = reason

    @property
    def n_flags(self) -> int:
        """Number of one-shot conditions raised so far (grows when a sample trips)."""
        return len(self._immediate)

    @property
    def force_N(self) -> float:
        """Contact force of the last valid wrench (N; module doc)."""
        return self._force_N

    # ------------------------------------------------------------------ decisions
    def retreat_direction(self) -> tuple[float, float, float]:
        """Unit wall normal in world pointing to the UAV's (free) side."""
        n = self._normal_w
        if self._plane is not None:
            a, b, c, d = self._plane
            n = np.array([a, b, c]) / math.sqrt(a * a + b * b + c * c)
            if self._p_uav is not None and float(n @ self._p_uav) + d / math.sqrt(
                    a * a + b * b + c * c) < 0:
                n = -n
        return (float(n[0]), float(n[1]), float(n[2]))

    def _conditions(self, mono_ns: int) -> tuple[dict[str, str], list[str], bool]:
        """(active trip conditions key -> reason, not-ready reasons, link lost)."""
        active: dict[str, str] = dict(self._immediate)
        waiting: list[str] = []
        newest: dict[str, int] = {}
        for t, i in self._inputs.items():
            d = self._domain(t)
            newest[d] = max(newest.get(d, i.stamp_ns), i.stamp_ns)
        for topic, limit in self.p.timeouts_s.items():
            inp = self._inputs.get(topic)
            if inp is None:
                waiting.append(f"waiting for {topic}")
                continue
            age = (newest[self._domain(topic)] - inp.stamp_ns) * 1e-9
            silent = (mono_ns - inp.rx_mono_ns) * 1e-9
            if age > limit:
                active[f"stale:{topic}"] = f"stale {topic}: {age * 1e3:.0f} ms > " \
                                           f"{limit * 1e3:.0f} ms"
            elif silent > self.p.silence_factor * limit:
                active[f"stale:{topic}"] = (f"silent {topic}: nothing for {silent * 1e3:.0f} ms "
                                            f"> {self.p.silence_factor * limit * 1e3:.0f} ms")
        for name in self.p.required_services:
            if name not in self._alive:
                if name in self._seen_services:
                    active[f"lost:{name}"] = f"service {name} lost (liveliness)"
                else:
                    waiting.append(f"waiting for service {name}")
        for k, reason in self._faults.items():
            gone = k[0] in self._seen_services and k[0] not in self._alive
            active[f"fault:{k[0]}:{k[1]}"] = reason + (GONE_NOTE.format(k[0]) if gone else "")
        active.update(self._held)
        if self._buckling_ref:
            active["buckling:reference"] = self._buckling_ref
        if self._estop:
            active["estop"] = self._estop
        if self._force_N > self.p.force_limit_N:
            active["force_limit"] = (f"contact force {self._force_N:.2f} N > limit "
                                     f"{self.p.force_limit_N:.2f} N")
        veh = self._inputs.get(VEHICLE)
        link_lost = False
        if veh is not None:
            if not self._link_ok:
                active["link"] = "companion link lost (vehicle/state link_ok false)"
                link_lost = True
            elif (mono_ns - veh.rx_mono_ns) * 1e-9 > self.p.link_lost_s:
                active["link"] = f"companion link lost: no {VEHICLE} for " \
                                 f"{(mono_ns - veh.rx_mono_ns) * 1e-9:.2f} s"
                link_lost = True
        if self.p.operator_timeout_s is not None:
            if self._operator_rx_mono is None:
                waiting.append("waiting for the operator heartbeat")
            elif (silent_ns := mono_ns - self._operator_rx_mono) > self.p.operator_timeout_s * 1e9:
                active["partition"] = (f"ground link lost: no operator heartbeat for "
                                       f"{silent_ns * 1e-9:.2f} s > {self.p.operator_timeout_s:.2f} s")
        return active, waiting, link_lost

    def _add_reasons(self, reasons: Mapping[str, str]) -> None:
        for k, r in reasons.items():
            if k not in self._reasons and len(self._reasons) < MAX_REASONS:
                self._reasons[k] = r

    def _enter(self, level: Level, now_ns: int, mono_ns: int) -> None:
        if level != self.level:
            self.level = level
            self._since_ns = now_ns
        if level == Level.RETREAT:
            if self._retreat_since_mono is None:
                self._retreat_since_mono = mono_ns
                self._wrench_rx_after_retreat = False
        else:
            self._retreat_since_mono = None

    def evaluate(self, now_ns: int, mono_ns: int) -> Decision:
        """The decision now. ``now_ns`` stamps ``since_ns``; ``mono_ns`` is supervisor time."""
        active, waiting, link_lost = self._conditions(mono_ns)
        if not self.armed:
            # start-up: inputs, links and start transients (force) that are not steady yet only
            # wait; anything else (a bad value, an e-stop, a lost service, a device fault) trips.
            self._immediate.pop("force_limit", None)
            if any(not (k.startswith("stale:") or k in ("link", "force_limit", "partition"))
                   for k in active):
                self.armed = True
            else:
                ready = not active and not waiting
                if not ready:
                    self._steady_since_mono = None
                elif self._steady_since_mono is None:
                    self._steady_since_mono = mono_ns
                since = self._steady_since_mono
                if since is not None and self.p.auto_arm:
                    steady_s = (mono_ns - since) * 1e-9
                    if steady_s >= self.p.arm_settle_s:
                        self.armed, self._reasons = True, {}
                        self._enter(Level.OK, now_ns, mono_ns)
                        return self._decision()
                    waiting = [f"settling: everything steady for {steady_s:.1f} of "
                               f"{self.p.arm_settle_s:.1f} s"]
                self._reasons = dict(list({**{w: w for w in waiting}, **active}.items())
                                     [:MAX_REASONS])
                self._enter(Level.HOLD, now_ns, mono_ns)
                return self._decision()
        force_trip = self._force_N > self.p.force_limit_N  # now, not the latched record
        if "partition" not in active:
            self._partition_since_mono = None
        elif self._partition_since_mono is None:
            self._partition_since_mono = mono_ns
        if active and not self.latched:
            self.latched, self._reasons = True, {}
            self._add_reasons(active)
            if link_lost:
                self._enter(Level.FAILSAFE, now_ns, mono_ns)
            elif set(active) == {"partition"}:  # hold on the wall through a short dropout
                self._enter(Level.HOLD, now_ns, mono_ns)
            elif self._in_contact or force_trip:
                self._enter(Level.RETREAT, now_ns, mono_ns)
            else:
                self._enter(Level.HOLD, now_ns, mono_ns)
        elif self.latched:
            self._add_reasons(active)
            if link_lost or self.level == Level.FAILSAFE:
                self._enter(Level.FAILSAFE, now_ns, mono_ns)
            elif force_trip:
                self._enter(Level.RETREAT, now_ns, mono_ns)
            elif (self.level == Level.HOLD and not self._partition_retreated
                  and self._partition_since_mono is not None
                  and mono_ns - self._partition_since_mono >= self.p.partition_grace_s * 1e9):
                self._partition_retreated = True
                self._add_reasons({"partition_retreat": "ground link still lost after "
                                   f"{self.p.partition_grace_s:.1f} s: retreat"})
                self._enter(Level.RETREAT, now_ns, mono_ns)
            elif self.level == Level.RETREAT and self._retreat_since_mono is not None:
                done = (self._wrench_rx_after_retreat and not self._in_contact
                        and "stale:" + WRENCH not in active)
                timed_out = (mono_ns - self._retreat_since_mono) * 1e-9 >= self.p.retreat_max_s
                if (done and self.p.buckling is not None and "buckling" in self._reasons
                        and (mono_ns - self._retreat_since_mono) * 1e-9
                        < self.p.buckling.retreat_min_s):
                    done = False  # the folding chain springs back: keep backing off a while
                if done or timed_out:
                    self._add_reasons({"retreat": "retreat done: out of contact" if done else
                                       f"retreat ended after {self.p.retreat_max_s:.2f} s"})
                    self._enter(Level.HOLD, now_ns, mono_ns)
        return self._decision()

    def _decision(self) -> Decision:
        return Decision(self.level, self.latched, tuple(self._reasons.values()), self._since_ns,
                        self.retreat_direction())

    def acknowledge_gone(self, names: Sequence[str]) -> str | None:
        """The operator says these services were removed for good: forget the trip faults they
        left. None if done; else why it is refused (nothing is forgotten then). A required
        service can never be acknowledged (it must come back: "service X lost" holds), nor one
        whose liveliness token is present (it speaks for itself on health), nor one never seen.
        """
        for name in names:
            if name in self.p.required_services:
                return f"{name} is a required service: it must come back, not be acknowledged"
            if name in self._alive:
                return f"{name} is alive: its own health decides its faults"
            if name not in self._seen_services:
                return f"{name} was never seen on the bus"
        for name in names:
            for k in [k for k in self._faults if k[0] == name]:
                del self._faults[k]
        return None

    def reset(self, now_ns: int, mono_ns: int,
              acknowledge_gone: Sequence[str] = ()) -> tuple[bool, str]:
        """Operator ``RESET_SAFETY``: clear the latch if nothing is active; (accepted, why).
        ``acknowledge_gone``: services the operator acknowledges as removed first
        (:meth:`acknowledge_gone`; a refused acknowledgement refuses the reset)."""
        self._immediate.clear()  # one-shot conditions: re-raised by the next bad sample
        if acknowledge_gone:
            refused = self.acknowledge_gone(acknowledge_gone)
            if refused is not None:
                why = f"reset refused: acknowledge_gone: {refused}"
                self._reasons.pop("reset", None)
                self._add_reasons({"reset": why[:200]})
                return False, why
        active, waiting, _ = self._conditions(mono_ns)
        if active or waiting:
            why = "reset refused: " + "; ".join([*active.values(), *waiting])
            self._reasons.pop("reset", None)
            self._add_reasons({"reset": why[:200]})
            return False, why
        self.latched, self.armed, self._reasons = False, True, {}
        self._partition_retreated = False
        self._enter(Level.OK, now_ns, mono_ns)
        if acknowledge_gone:
            return True, f"reset by operator (acknowledged gone: {', '.join(acknowledge_gone)})"
        return True, "reset by operator"

    def latch_restart(self, now_ns: int, restarts: int) -> None:
        """Start latched in HOLD because this supervisor was restarted (``restarts`` > 0 times
        by its launcher): whatever it missed while it was down, it must not arm by itself.
        Only :meth:`reset` clears it, once no condition is active."""
        self.armed = self.latched = True
        self._reasons = {}
        self._add_reasons({RESTARTED: f"{RESTARTED}: restart {restarts} by the launcher; "
                                      "hold until the operator resets"})
        self._enter(Level.HOLD, now_ns, 0)
        self._since_ns = now_ns

    def summary(self) -> Mapping[str, object]:
        """Inputs and services as seen now (for logs and health)."""
        return {"inputs": {t: i.stamp_ns for t, i in self._inputs.items()},
                "alive": sorted(self._alive), "force_N": self._force_N,
                "in_contact": self._in_contact, "level": self.level.name}
