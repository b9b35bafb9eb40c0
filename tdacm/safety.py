"""Safety supervisor logic: pure, deterministic, driven by message stamps and a caller's clock.

The ``safety`` service (``services/safety``) feeds every sample it receives into a
:class:`SafetySupervisor` together with the supervisor's own monotonic receive time, and calls
:meth:`SafetySupervisor.evaluate` periodically. No clock, bus or file is touched here: the same
calls give the same decisions (tests drive it with synthetic times).

Time. Two clocks are used and never mixed:

- **data time**: ``header.stamp_ns`` of the inputs (the clock of the run: wall time on hardware,
  sim time in simulation). The *age* of an input is ``newest stamp of all inputs - its stamp``,
  exactly as the controller judges its own inputs (a loaded machine that stalls every stream at
  once does not look like one stale sensor; a dead camera while the F/T keeps streaming does).
- **supervisor time**: the supervisor's monotonic receive time ``mono_ns``. An input that is
  *silent* for ``silence_factor`` times its timeout (nothing received at all) is stale too: this
  catches a whole stack that stopped, where data time stands still.

A stamp more than ``clock_jump_s`` ahead of the newest other input, or going back by more than
that, is a clock jump: the supervisor trips (the inputs no longer share one clock). A jump of the
supervisor host's own wall clock changes nothing here (only monotonic time is used).

Levels (``tdacm.v1.SafetySafetyState.Level``) and the ordered safe state:

- ``HOLD`` (1): zero arm strain rates with the tendons held taut, UAV zero-velocity hold.
- ``RETREAT`` (2): entered instead of HOLD when the trip happens in contact (``|f| >
  contact_threshold_N`` on the last valid wrench) or on a force-limit trip: the arm is held and
  the UAV backs off along the wall normal (``retreat_direction``, world, pointing to the free
  side) until a fresh wrench shows no contact, or for at most ``retreat_max_s``; then HOLD.
- ``FAILSAFE`` (3): the companion link is lost (``vehicle/state.link_ok`` false, or no
  ``vehicle/state`` for ``link_lost_s``): the autopilot's own failsafe.

Ground partition (``operator_timeout_s``, off unless set): the ground station's heartbeat
(``operator/heartbeat``) silent for longer than that trips, but HOLDs even in contact, since a
short radio dropout should not pull the probe off the wall. If the heartbeat is still missing
``partition_grace_s`` later, the level goes to RETREAT (then HOLD, as any retreat). The trip
latches: the operator resets it once the link is back.

Every trip is latched with its reasons: the level never returns to OK by itself (RETREAT ends in
HOLD, FAILSAFE stays). Only :meth:`SafetySupervisor.reset` (operator ``RESET_SAFETY``) clears it,
and only while no condition is active; a refused reset says why. At start the level is HOLD,
unlatched, "waiting for" the inputs and services; it becomes OK by itself once all are there
and have stayed steady for ``arm_settle_s`` (``auto_arm``), or on the first operator reset.

Buckling guard (``buckling``, off unless set; :mod:`tdacm.buckling`): a reference f_dn past a
margin of the pushing chain's critical load trips while it lasts (HOLD before the push), a
contact force past the limit or strain/yaw rates growing in contact trip latched (RETREAT, for
at least ``retreat_min_s``). Feed ``on_reference_force``, ``on_arm`` and ``on_vehicle``'s
``yaw_rate``.

The contact force is ``f_n = n_ft . f`` with ``contact_axis_ft`` the unit push direction in the
F/T frame (the controller's ``f_n``: tool axis through ``T_tip_ft``, sign included), or ``|f|``
when no axis is given (an upper bound of any normal force, so a limit on it is conservative).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from tdacm.buckling import BucklingGuard, BucklingParams
from tdacm.errors import ConfigError

LINES, WRENCH, VEHICLE = "vision/lines", "force/wrench", "vehicle/state"
MAX_REASONS = 16
# a trip fault of a service whose liveliness token is gone: it holds until that service's own
# health clears it, or the operator acknowledges its removal (SafetySupervisor.reset)
GONE_NOTE = " (service {0} gone; if it was removed: tdacm operator reset --ack-gone {0})"


class Level(enum.IntEnum):
    """``tdacm.v1.SafetyState.Level``."""

    OK = 0
    HOLD = 1
    RETREAT = 2
    FAILSAFE = 3


@dataclass(frozen=True)
class SafetyParams:
    """Thresholds of the supervisor (SI units; defaults are issue 8's).

    timeouts_s: data-age limit per input topic (s); silence_factor: an input with nothing received
    for ``factor * timeout`` of supervisor time is stale too; force_limit_N: limit on ``|f|`` (N);
    contact_threshold_N: ``|f|`` above which the arm is in contact; force_range_N /
    torque_range_Nm: per-component plausibility range of a wrench; rho_range: ``|rho|`` of a line
    (normalised image units); speed_range: ``|v|`` of the vehicle (m/s); geofence_min/max: world
    box for the UAV position (m); required_services: instance names whose liveliness tokens must
    be present; trip_faults: health fault names that trip when active in any service;
    clock_jump_s: stamp discontinuity that counts as a clock jump; retreat_max_s: longest
    retreat (s); link_lost_s: ``vehicle/state`` silence that means the companion link is lost;
    wall_normal_w: default retreat direction (unit, world, to the free side); auto_arm: OK by
    itself at start once everything is there; arm_settle_s: supervisor time (s) for which every
    input and service must have been there with no condition active before that automatic OK
    (start transients of a just-launched stack, a sensor still flapping, end the wait instead of
    tripping the run; 0: at once); contact_axis_ft: unit vector in ``ft`` with
    ``f_n = contact_axis_ft . f`` (None: ``|f|``); clock_domains: topic -> name of the clock
    its stamps come from (default "run"): ages and jumps compare stamps within one domain only,
    so a topic alone in its domain is judged by silence alone (e.g. a sim-stamped input next
    to wall-stamped devices in hardware-in-the-loop).
    """

    timeouts_s: Mapping[str, float] = field(default_factory=lambda: {
        LINES: 0.2, WRENCH: 0.02, VEHICLE: 0.1})
    silence_factor: float = 3.0
    force_limit_N: float = 15.0
    contact_threshold_N: float = 0.5
    force_range_N: float = 500.0
    torque_range_Nm: float = 50.0
    rho_range: float = 10.0
    speed_range: float = 20.0
    geofence_min: tuple[float, float, float] = (-50.0, -50.0, -1.0)
    geofence_max: tuple[float, float, float] = (50.0, 50.0, 30.0)
    required_services: tuple[str, ...] = ()
    trip_faults: tuple[str, ...] = ("frozen_stream", "stream_lost", "device_status", "diverged",
                                    "handler_errors_repeated")
    clock_jump_s: float = 0.5
    retreat_max_s: float = 1.0
    link_lost_s: float = 1.0
    wall_normal_w: tuple[float, float, float] = (0.0, -1.0, 0.0)
    contact_axis_ft: tuple[float, float, float] | None = None
    clock_domains: Mapping[str, str] = field(default_factory=dict)
    auto_arm: bool = True
    arm_settle_s: float = 0.0
    operator_timeout_s: float | None = None  # s of operator-heartbeat silence that is a partition
    partition_grace_s: float = 5.0  # s of HOLD on a partition before the retreat
    buckling: BucklingParams | None = None  # the buckling guard (tdacm.buckling); None: off

    def __post_init__(self) -> None:
        for topic, t in self.timeouts_s.items():
            if not (math.isfinite(t) and t > 0):
                raise ConfigError(f"timeout of {topic} must be finite and > 0 s, got {t}")
        for name in ("silence_factor", "force_limit_N", "force_range_N", "torque_range_Nm",
                     "rho_range", "speed_range", "clock_jump_s", "retreat_max_s", "link_lost_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {v}")
        for name in ("operator_timeout_s", "partition_grace_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be finite and > 0 s, got {v}")
        if not (math.isfinite(self.arm_settle_s) and self.arm_settle_s >= 0):
            raise ConfigError(f"arm_settle_s must be finite and >= 0 s, got {self.arm_settle_s}")
        if not 0 <= self.contact_threshold_N < self.force_limit_N:
            raise ConfigError(f"contact_threshold_N must be in [0, force_limit_N), got "
                              f"{self.contact_threshold_N} (limit {self.force_limit_N})")
        if any(lo >= hi for lo, hi in zip(self.geofence_min, self.geofence_max, strict=True)):
            raise ConfigError(f"geofence_min {self.geofence_min} must be below geofence_max "
                              f"{self.geofence_max} on every axis")
        n = float(np.linalg.norm(self.wall_normal_w))
        if not (math.isfinite(n) and n > 0):
            raise ConfigError(f"wall_normal_w must be a non-zero vector, got {self.wall_normal_w}")


@dataclass(frozen=True)
class Decision:
    """What ``safety/state`` says: level, latched, reasons, since (caller's ns), direction."""

    level: Level
    latched: bool
    reasons: tuple[str, ...]
    since_ns: int
    retreat_direction: tuple[float, float, float]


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

    # ------------------------------------------------------------------ inputs
    def _stamp(self, topic: str, stamp_ns: int, mono_ns: int) -> None:
        """Accept a valid sample's stamp, flagging clock jumps against the other inputs."""
        prev = self._inputs.get(topic)
        jump = int(self.p.clock_jump_s * 1e9)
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
        if F.shape != (6,) or not _finite(F):
            self._immediate["invalid:wrench"] = f"invalid {WRENCH}: {F.tolist()}"
            return
        if (np.abs(F[3:]) > self.p.force_range_N).any() or (
                np.abs(F[:3]) > self.p.torque_range_Nm).any():
            self._immediate["range:wrench"] = f"{WRENCH} out of range: {np.round(F, 3).tolist()}"
            return
        if status_error:
            self._immediate["status:wrench"] = f"{WRENCH} device error: {status_error}"
        self._stamp(WRENCH, stamp_ns, mono_ns)
        axis = self.p.contact_axis_ft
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


# ---------------------------------------------------------------------- fail closed (issue 17)
SUPERVISOR_PERIOD_S = 0.1
"""The supervisor's ``publish_period_s`` default: ``safety/state`` at least this often."""
SAFETY_DEADLINE_S = 3 * SUPERVISOR_PERIOD_S
"""Default freshness deadline of ``safety/state`` at every actuator: 3 supervisor periods."""
RESTARTED = "supervisor_restarted"
"""Cause a restarted supervisor starts latched with (only the operator's reset clears it)."""


@dataclass(frozen=True)
class GateDecision:
    """The level an actuator obeys: ``level``; ``fresh`` false when the supervisor's word is
    missing or older than the deadline (then ``level`` is HOLD and ``reason`` says why)."""

    level: Level
    fresh: bool
    reason: str


def safety_gate(level: int | None, rx_mono_ns: int | None, now_mono_ns: int,
                deadline_s: float = SAFETY_DEADLINE_S) -> GateDecision:
    """Fail closed: the level of the latest ``safety/state`` only while it is fresh.

    ``level``: that sample's level (None: none received yet); ``rx_mono_ns``: when this process
    received it, on its own monotonic clock (ns); ``now_mono_ns``: the same clock now. Missing,
    older than ``deadline_s`` (s) or an unknown level: HOLD. Freshness is judged by receipt
    time, not by the message's stamp: the stamp is in the clock of the run (sim time in
    simulation, the recording's time under replay), which can stand still, run faster than
    the wall or come from another host, while a dead supervisor is a matter of wall time here.
    """
    if not (math.isfinite(deadline_s) and deadline_s > 0):
        raise ConfigError(f"safety deadline must be finite and > 0 s, got {deadline_s}")
    if level is None or rx_mono_ns is None:
        return GateDecision(Level.HOLD, False, "no safety/state from the supervisor yet")
    age_ns = now_mono_ns - rx_mono_ns
    if age_ns > round(deadline_s * 1e9):  # in ns: exact at the deadline
        return GateDecision(Level.HOLD, False, f"safety/state stale: {age_ns * 1e-6:.0f} ms > "
                                               f"{deadline_s * 1e3:.0f} ms")
    try:
        return GateDecision(Level(level), True, "")
    except ValueError:
        return GateDecision(Level.HOLD, True, f"unknown safety level {level}")
