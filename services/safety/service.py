"""Safety supervisor service: inputs, liveliness and health -> :mod:`tdacm.safety` -> ``safety/state``.

Inputs: vision/lines, force/wrench, vehicle/state (each checked for staleness, NaN/inf and
range; the runtime's own NaN filter is off here so that a bad sample trips instead of merely
going missing), safety/estop, operator/cmd (RESET_SAFETY), controller/reference (the wall plane
for the retreat direction), health/* (device faults such as ``frozen_stream``) and the
liveliness tokens ``tdacm/<robot>/@live/*``. Malformed or wrong-type samples on a watched input
trip as well. Output: ``safety/state`` at once on every change and every ``publish_period_s``
(the actuators hold on a ``safety/state`` older than 3 periods: fail closed).

Restarts: started again by its launcher (``TDACM_RESTART_COUNT`` > 0, set by ``tdacm up``), the
supervisor starts latched in HOLD with the cause ``supervisor_restarted`` whatever ``auto_arm``
says (``restart_latch``): it cannot know what it missed while it was down, so only the
operator's RESET_SAFETY arms it again.

Optional takeover (``takeover_commands``): while the controller's token is gone and the level is
not OK, the supervisor itself publishes the safe ``vehicle/cmd`` (hold, or retreat along the
wall normal) and ``arm/cmd`` HOLD. Off by default (the vehicle and tendons services hold on
their own command timeouts); the secured deployment's ACL lets this identity publish them.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Any, Literal

import numpy as np
from pydantic import Field

from schemas import (
    arm_pb2,
    codec,
    controller_pb2,
    force_pb2,
    runtime_pb2,
    safety_pb2,
    vehicle_pb2,
    vision_pb2,
)
from services.runtime import Service, ServiceSettings, Subscription, run_service
from services.runtime.children import restart_count
from services.runtime.commands import only_safer
from tdacm import buckling, guards
from tdacm import safety as sf
from tdacm.devices import rdt
from tdacm.quat import unit_quat_to_R

Op = safety_pb2.OperatorCommand


class SafetySettings(ServiceSettings):
    """Settings of the safety supervisor (``--set key=value``); see :class:`tdacm.safety.SafetyParams`."""

    lines_timeout_s: float = Field(0.2, gt=0.0)
    wrench_timeout_s: float = Field(0.02, gt=0.0)
    vehicle_timeout_s: float = Field(0.1, gt=0.0)
    watch: list[str] = Field(default_factory=lambda: [sf.LINES, sf.WRENCH, sf.VEHICLE],
                             description="inputs checked for staleness (subset of the three)")
    silence_factor: float = Field(3.0, gt=0.0)
    force_limit_N: float = Field(15.0, gt=0.0)
    contact_threshold_N: float = Field(0.5, ge=0.0)
    force_range_N: float = Field(500.0, gt=0.0)
    torque_range_Nm: float = Field(50.0, gt=0.0)
    rho_range: float = Field(10.0, gt=0.0)
    speed_range: float = Field(20.0, gt=0.0)
    geofence_min: tuple[float, float, float] = (-50.0, -50.0, -1.0)
    geofence_max: tuple[float, float, float] = (50.0, 50.0, 30.0)
    required_services: list[str] = Field(default_factory=lambda: ["controller"])
    trip_faults: list[str] = Field(default_factory=lambda: list(sf.SafetyParams().trip_faults))
    clock_jump_s: float = Field(0.5, gt=0.0)
    retreat_max_s: float = Field(1.0, gt=0.0)
    retreat_speed: float = Field(0.05, ge=0.0, description="m/s, takeover retreat only")
    link_lost_s: float = Field(1.0, gt=0.0)
    wall_normal: tuple[float, float, float] = (0.0, -1.0, 0.0)
    contact_force: Literal["tool_axis", "norm"] = Field(
        "tool_axis", description="f_n along the tool axis as the controller computes it "
        "(model_preset's T_tip_ft, tip x, wall pushes back), or |f|")
    model_preset: str = Field("seed", description="tdacm.model preset for T_tip_ft")
    clock_domains: dict[str, str] = Field(
        default_factory=dict, description="topic -> clock its stamps come from (default 'run')")
    auto_arm: bool = Field(True, description="OK at start once all inputs and services are "
                           "there; false: the operator's first RESET_SAFETY arms it")
    arm_settle_s: float = Field(0.0, ge=0.0, description="s that every input and service must "
                                "be there and steady before the automatic OK (auto_arm)")
    check_period_s: float = Field(0.005, gt=0.0, description="evaluation period (s)")
    publish_period_s: float = Field(sf.SUPERVISOR_PERIOD_S, gt=0.0, description="s: "
                                    "safety/state at least this often, changed or not")
    restart_latch: bool = Field(True, description="restarted by the launcher "
                                "(TDACM_RESTART_COUNT > 0): start latched in HOLD, "
                                "supervisor_restarted, until the operator resets")
    takeover_commands: bool = False
    controller_instance: str = "controller"
    # stuck-at checks (tdacm/guards.py; docs/safety.md, "Input guards"): 0 or None turns one off
    stuck_wrench_exact_samples: int = Field(
        20, ge=0, description="force/wrench samples held bit-identical while the sequence "
        "advances that mean a stuck sensor (20 ms at 1 kHz; a noisy sensor never repeats)")
    stuck_wrench_window: int = Field(100, ge=2, description="samples per noise-floor block")
    stuck_force_noise_floor_N: float | None = Field(
        5e-4, ge=0.0, description="N: force std below which (with the torque's) a block of "
        "wrenches is stuck; a tenth of the sim's and a Nano17's noise (0.005 N)")
    stuck_torque_noise_floor_Nm: float | None = Field(
        2.5e-6, ge=0.0, description="N m: the torque's floor (the sim's noise: 2.5e-5 N m)")
    stuck_lines_exact_frames: int = Field(
        15, ge=0, description="vision/lines messages whose (theta, rho) of every line stay "
        "within stuck_lines_tol of the frame before while the sequence advances: a stuck "
        "camera (0.5 s at 30 fps; 0: off, e.g. for a sim rendered without noise)")
    stuck_lines_tol: float = Field(
        1e-9, ge=0.0, description="rad, normalised: 1e-6 px; a camera's noise moves the "
        "subpixel fit by 1e-4 and more, a repeated frame through the tracker by less")
    operator_timeout_s: float | None = Field(
        None, gt=0.0, description="s of silence of the ground's operator/heartbeat that is a "
        "partition (HOLD, even in contact); None: no ground required (one-machine stacks)")
    partition_grace_s: float = Field(5.0, gt=0.0, description="s of HOLD on a partition "
                                     "before the retreat")
    # buckling guard (tdacm/buckling.py; docs/safety.md, "Buckling guard")
    plant_dynamics: Literal["kinematic", "full"] = Field(
        "kinematic", description="the plant the stack runs, as the controller's setting: "
        "'full' (the full dynamics, or the aircraft) turns the buckling guard on; the "
        "kinematic plant realises any push and cannot buckle")
    model_basis: str | None = Field(
        None, description="the strain basis of arm/state's q (the sim's or the tendon "
        "service's model); None: the dynamics' own (tdacm.model.params.plant_basis: quadratic "
        "with plant_dynamics 'full'). The buckling guard's bending rate is the RMS of the "
        "strain-rate field on it")
    buckling_guard: bool | None = Field(
        None, description="the buckling guard on/off; None: on with plant_dynamics 'full'")
    buckling_chain_limit_N: float | None = Field(
        None, gt=0.0, description="N: the chain limit; None: model_preset's "
        "(tdacm.buckling.CHAIN_LIMITS_N, the envelope's converged value)")
    buckling_reference_fraction: float = Field(
        0.9, gt=0.0, description="f_dn above this x the limit is refused (HOLD before the push)")
    buckling_force_fraction: float = Field(
        1.0, gt=0.0, description="measured f_n above this x the limit trips (RETREAT)")
    buckling_strain_rate_max: float | None = Field(
        buckling.STRAIN_RATE_MAX, gt=0.0, description="1/(m s): mean ||arm/state.q_dot|| "
        "over buckling_window_s, growing, in contact that trips (the envelope's fold onset); "
        "None: off")
    buckling_yaw_rate_max: float | None = Field(
        buckling.YAW_RATE_MAX, gt=0.0, description="rad/s: mean |yaw rate| over "
        "buckling_window_s, growing, in contact that trips; None: off")
    buckling_window_s: float = Field(0.05, gt=0.0, description="s: the block of the rates' "
                                     "means")
    buckling_growth_windows: int = Field(3, ge=1, description="block means in a row that "
                                         "must each exceed the one before (a growing mode)")
    buckling_retreat_min_s: float = Field(1.0, gt=0.0, description="s: a buckling trip's "
                                          "retreat goes on this long even once out of contact")

    def buckling_params(self) -> buckling.BucklingParams | None:
        """The buckling guard's thresholds, or None when it is off."""
        on = (self.plant_dynamics == "full" if self.buckling_guard is None
              else self.buckling_guard)
        if not on:
            return None
        limit, label = self.buckling_chain_limit_N, "set"
        if limit is None:
            limit, label = buckling.chain_limit(self.model_preset), self.model_preset
        return buckling.BucklingParams(
            limit, reference_fraction=self.buckling_reference_fraction,
            force_fraction=self.buckling_force_fraction,
            strain_rate_max=self.buckling_strain_rate_max,
            yaw_rate_max=self.buckling_yaw_rate_max, window_s=self.buckling_window_s,
            growth_windows=self.buckling_growth_windows,
            retreat_min_s=self.buckling_retreat_min_s, contact_N=self.contact_threshold_N,
            label=label, strain_metric=self._strain_metric())

    def _strain_metric(self) -> tuple[tuple[float, ...], ...] | None:
        """The Gram matrix of the arm/state basis (tdacm.model.basis.strain_gram), or None
        for one constant section (where it is the identity)."""
        from tdacm.model.basis import discretise, strain_gram
        from tdacm.model.params import SimParams, plant_basis

        basis = plant_basis(self.plant_dynamics, self.model_basis)
        if basis is None:
            return None
        arm = SimParams.preset(self.model_preset).with_basis(basis).arm
        return tuple(tuple(float(x) for x in row) for row in strain_gram(discretise(arm)))

    def params(self) -> sf.SafetyParams:
        timeouts = {sf.LINES: self.lines_timeout_s, sf.WRENCH: self.wrench_timeout_s,
                    sf.VEHICLE: self.vehicle_timeout_s}
        unknown = set(self.watch) - set(timeouts)
        if unknown:
            from tdacm.errors import ConfigError
            raise ConfigError(f"watch: unknown inputs {sorted(unknown)}; expected a subset of "
                              f"{sorted(timeouts)}")
        return sf.SafetyParams(
            timeouts_s={k: v for k, v in timeouts.items() if k in self.watch},
            silence_factor=self.silence_factor, force_limit_N=self.force_limit_N,
            contact_threshold_N=self.contact_threshold_N, force_range_N=self.force_range_N,
            torque_range_Nm=self.torque_range_Nm, rho_range=self.rho_range,
            speed_range=self.speed_range, geofence_min=self.geofence_min,
            geofence_max=self.geofence_max, required_services=tuple(self.required_services),
            trip_faults=tuple(self.trip_faults), clock_jump_s=self.clock_jump_s,
            retreat_max_s=self.retreat_max_s, link_lost_s=self.link_lost_s,
            wall_normal_w=self.wall_normal, auto_arm=self.auto_arm,
            arm_settle_s=self.arm_settle_s, operator_timeout_s=self.operator_timeout_s,
            partition_grace_s=self.partition_grace_s,
            contact_axis_ft=self.contact_axis_ft(), clock_domains=dict(self.clock_domains),
            buckling=self.buckling_params())

    def contact_axis_ft(self) -> tuple[float, float, float] | None:
        """``n_ft`` with ``f_n = n_ft . f_ft``: the controller's ``-x_tip`` seen in ``ft``."""
        if self.contact_force == "norm":
            return None
        from tdacm.model import SimParams
        from tdacm.model.tool import tool_axis

        return tool_axis(SimParams.preset(self.model_preset)).axis_ft


def _mono_ns() -> int:
    return time.monotonic_ns()


class SafetyService(Service[SafetySettings]):
    name = "safety"
    settings_type = SafetySettings

    def setup(self) -> None:
        s = self.settings
        self.sup = sf.SafetySupervisor(s.params())
        restarts = restart_count()
        if restarts and s.restart_latch:
            self.sup.latch_restart(self.clock.now_ns(), restarts)
            self.health.count("restarted_latched")
            self.log.warning("restarted by the launcher (%d): latched in HOLD until the "
                             "operator resets", restarts)
        self.pub = self.publisher("safety/state", safety_pb2.SafetyState, express=True)
        self.pub_vehicle = self.pub_arm = None
        if s.takeover_commands:
            self.pub_vehicle = self.publisher("vehicle/cmd", vehicle_pb2.VehicleCommand,
                                              express=True)
            self.pub_arm = self.publisher("arm/cmd", arm_pb2.ArmCommand, express=True)
        self.inputs: dict[str, Subscription[Any]] = {
            # every sample of each stream is checked too: rings of about 1 s at the stream's
            # top rate (lines 30-60 Hz, vehicle state 100-250 Hz), so that a stall of the
            # supervisor as long as its staleness thresholds loses none (a 16-sample ring
            # overflowed on 160 ms stalls in a soak)
            sf.LINES: self.subscribe(sf.LINES, vision_pb2.LineFeatures, self.on_lines, queue=64,
                                     check_finite=False),
            # every wrench is checked (NaN, range, force limit): 1 s of a 1 kHz stream, in
            # batches at each check tick (check_period_s) rather than one wake-up per sample
            sf.WRENCH: self.subscribe(sf.WRENCH, force_pb2.WrenchStamped, self.on_wrench,
                                      queue=1024, check_finite=False, dispatch="tick"),
            sf.VEHICLE: self.subscribe(sf.VEHICLE, vehicle_pb2.VehicleState, self.on_vehicle,
                                       queue=256, check_finite=False),
        }
        self._bad_counts = {t: 0 for t in self.inputs}
        floor = (None if s.stuck_force_noise_floor_N is None
                 or s.stuck_torque_noise_floor_Nm is None
                 else (s.stuck_torque_noise_floor_Nm,) * 3 + (s.stuck_force_noise_floor_N,) * 3)
        self.stuck: dict[str, guards.StuckDetector] = {}
        if s.stuck_wrench_exact_samples or floor is not None:
            self.stuck[sf.WRENCH] = guards.StuckDetector(guards.StuckParams(
                s.stuck_wrench_exact_samples, s.stuck_wrench_window, floor), 6)
        self._stuck_lines = s.stuck_lines_exact_frames
        self._lines_n = -1
        self.subscribe("safety/estop", safety_pb2.EStop, self.on_estop, queue=16,
                       check_finite=False, newer_only=True, safe=only_safer)
        self.subscribe("operator/cmd", Op, self.on_operator, queue=16, newer_only=True,
                       safe=only_safer)
        self.subscribe("operator/heartbeat", Op, self.on_operator_heartbeat)
        self.subscribe("controller/reference", controller_pb2.Reference, self.on_reference)
        if self.sup.p.buckling is not None:  # the bending rates (tdacm.buckling)
            self.subscribe("arm/state", arm_pb2.ArmState, self.on_arm, queue=256,
                           check_finite=False)
            self.log.info("buckling guard on: %s", self.sup.p.buckling)
        self._buckling_counted = False
        self.subscribe("health/*", runtime_pb2.Health, self.on_health, queue=64)
        self._live: collections.deque[tuple[str, bool]] = collections.deque()
        self._live_lock = threading.Lock()
        prefix = self.key("@live") + "/"

        def on_token(sample: Any) -> None:  # Zenoh thread: enqueue only
            name = str(sample.key_expr).removeprefix(prefix)
            with self._live_lock:
                self._live.append((name, str(sample.kind).endswith("PUT")))
            self.wake()

        assert self.session is not None
        self._live_sub = self.session.liveliness().declare_subscriber(
            self.key("@live/**"), on_token, history=True)
        self.last: sf.Decision | None = None
        self._last_pub_mono = 0.0
        self._last_takeover_mono = 0.0
        self._controller_alive = False
        self.every(s.check_period_s, self.check)

    # ------------------------------------------------------------------ decode
    def on_wrench(self, m: force_pb2.WrenchStamped) -> None:
        status = ""
        if m.status and rdt.classify_status(m.status) is rdt.StatusSeverity.ERROR:
            status = f"0x{m.status:08X} " + ", ".join(rdt.decode_status(m.status))
        n = self.sup.n_flags
        # finite=False: a NaN must reach the supervisor, which trips on it (the runtime's filter
        # is off here for the same reason)
        F = codec.decode_wrench_vector(m.wrench, finite=False)
        self.sup.on_wrench(m.header.stamp_ns, _mono_ns(), F, status)
        if self._stuck_check(sf.WRENCH, m.header.seq, F) or self.sup.n_flags != n or (
                self.sup.force_N > self.settings.force_limit_N):
            self.check(self.clock.now_ns())

    def _stuck_check(self, topic: str, seq: int, values: np.ndarray) -> bool:
        """Feed the stuck-at check of ``topic``; True when it has just become stuck. A stuck
        input is a trip condition while it lasts (a reset is refused) and the ``stuck_stream``
        fault on this service's health, counted per rising edge."""
        det = self.stuck.get(topic)
        if det is None or not all(map(math.isfinite, values.tolist())):
            return False
        was = det.stuck
        why = det.update(seq, values)
        if why is None and was:
            self.sup.hold_condition(f"stuck:{topic}", None)
            self.health.set_fault("stuck_stream", any(d.stuck for d in self.stuck.values()))
        elif why is not None and not was:
            self.sup.hold_condition(f"stuck:{topic}", f"stuck {topic}: {why}")
            self.health.set_fault("stuck_stream", True, f"{topic}: {why}"[:300])
            self.health.count(f"stuck.{topic}")
            self.log.error("stuck %s: %s", topic, why)
            return True
        return False

    def on_lines(self, m: vision_pb2.LineFeatures) -> None:
        n = self.sup.n_flags
        s = codec.decode_lines(m, finite=False).s_flat
        self.sup.on_lines(m.header.stamp_ns, _mono_ns(), s)
        stuck = False
        if self._stuck_lines and s.size:
            # features are nearly constant while nothing moves, so no noise floor: only lines
            # that stay put to 1e-6 px over many frames count (a real or rendered sensor's
            # noise moves the subpixel fit on every frame); a change of line count starts over
            if len(s) != self._lines_n:
                self._lines_n = len(s)
                self.sup.hold_condition(f"stuck:{sf.LINES}", None)
                self.stuck[sf.LINES] = guards.StuckDetector(
                    guards.StuckParams(self._stuck_lines, 2, None,
                                       self.settings.stuck_lines_tol), len(s))
            stuck = self._stuck_check(sf.LINES, m.header.seq, s)
        if stuck or self.sup.n_flags != n:
            self.check(self.clock.now_ns())

    def on_vehicle(self, m: vehicle_pb2.VehicleState) -> None:
        n = self.sup.n_flags
        p, q = codec.decode_pose(m.pose, finite=False)
        v = codec.decode_vector3(m.velocity_world, finite=False)
        yaw_rate = None
        if q.any():  # the body rate about world z (twist is in the uav frame)
            R = unit_quat_to_R(q)
            yaw_rate = float(R[2] @ codec.decode_twist(m.twist, finite=False).angular)
        self.sup.on_vehicle(m.header.stamp_ns, _mono_ns(), p, v, m.link_ok, yaw_rate)
        if self.sup.n_flags != n:
            self.check(self.clock.now_ns())

    def on_estop(self, m: safety_pb2.EStop) -> None:
        self.sup.on_estop(m.engaged, m.reason, m.source)
        self.log.warning("e-stop %s by %s: %s", "engaged" if m.engaged else "released",
                         m.source, m.reason)
        self.check(self.clock.now_ns())

    def on_operator(self, m: safety_pb2.OperatorCommand) -> None:
        if m.action != Op.RESET_SAFETY:
            return
        ok, why = self.sup.reset(self.clock.now_ns(), _mono_ns(), tuple(m.acknowledge_gone))
        self.health.count("resets" if ok else "resets_refused")
        self.log.warning("RESET_SAFETY from %s: %s", m.source or "operator", why)
        self.check(self.clock.now_ns())

    def on_operator_heartbeat(self, m: safety_pb2.OperatorCommand) -> None:
        self.sup.on_operator_heartbeat(_mono_ns())

    def on_reference(self, m: controller_pb2.Reference) -> None:
        r = codec.decode_reference(m, finite=False)  # the supervisor checks what it uses
        if len(r.plane_w) == 4:
            self.sup.on_plane(r.plane_w)
        self.sup.on_reference_force(r.f_dn)

    def on_arm(self, m: arm_pb2.ArmState) -> None:
        n = self.sup.n_flags
        self.sup.on_arm(m.header.stamp_ns, codec.decode_doubles(m, "q_dot", finite=False).tolist())
        if self.sup.n_flags != n:
            self.check(self.clock.now_ns())

    def on_health(self, m: runtime_pb2.Health) -> None:
        self.sup.on_health(m.service, [(f.name, f.active, f.detail) for f in m.faults])

    # ------------------------------------------------------------------ decide, publish
    def _drain_liveliness(self) -> None:
        with self._live_lock:
            events = list(self._live)
            self._live.clear()
        for name, alive in events:
            self.sup.on_liveliness(name, alive)
            if name == self.settings.controller_instance:
                self._controller_alive = alive
            if name != self.instance:
                self.log.info("liveliness: %s %s", name, "up" if alive else "lost")

    def _malformed_inputs(self) -> None:
        for topic, sub in self.inputs.items():
            bad = sub.stats.decode_errors + sub.stats.wrong_type
            if bad != self._bad_counts[topic] and topic in self.sup.p.timeouts_s:
                self.sup.flag(f"malformed:{topic}",
                              f"{bad - self._bad_counts[topic]} malformed or wrong-type samples "
                              f"on {topic}")
                self._bad_counts[topic] = bad

    def check(self, now_ns: int) -> None:
        self._drain_liveliness()
        self._malformed_inputs()
        d = self.sup.evaluate(now_ns, _mono_ns())
        prev = self.last
        changed = prev is None or (d.level, d.latched, d.reasons) != (
            prev.level, prev.latched, prev.reasons)
        mono = time.monotonic()
        if changed or mono - self._last_pub_mono >= self.settings.publish_period_s:
            self._publish(now_ns, d)
            self._last_pub_mono = mono
            if changed and (prev is None or d.level != prev.level or d.latched != prev.latched):
                self.log.warning("safety %s%s: %s", d.level.name,
                                 " (latched)" if d.latched else "", "; ".join(d.reasons))
                if d.latched and (prev is None or not prev.latched):
                    self.health.count("trips")
        self.last = d
        if changed:
            self.health.set_fault("tripped", d.latched, "; ".join(d.reasons)[:300])
            buckled = d.latched and any(r.startswith("buckling") for r in d.reasons)
            if buckled and not self._buckling_counted:
                self.health.count("buckling_trips")
            self._buckling_counted = buckled
        if (self.pub_vehicle is not None and not self._controller_alive
                and d.level != sf.Level.OK and mono - self._last_takeover_mono >= 0.02):
            self._takeover(now_ns, d)
            self._last_takeover_mono = mono

    def _publish(self, now_ns: int, d: sf.Decision) -> None:
        m = safety_pb2.SafetyState(latched=d.latched, since_ns=d.since_ns)
        m.level = safety_pb2.SafetyState.Level.Value(d.level.name)
        m.header.stamp_ns, m.header.frame_id = now_ns, "world"
        m.reasons.extend(d.reasons)
        codec.encode_vector3(m.retreat_direction, d.retreat_direction)
        self.pub.put(m)

    def _takeover(self, now_ns: int, d: sf.Decision) -> None:
        assert self.pub_vehicle is not None and self.pub_arm is not None
        if d.level == sf.Level.RETREAT:
            v = codec.vehicle_command(now_ns, [self.settings.retreat_speed * c
                                               for c in d.retreat_direction])
        else:
            v = codec.vehicle_command(now_ns, None, hold=True)
        self.pub_vehicle.put(v)
        self.pub_arm.put(codec.arm_command(now_ns, arm_pb2.ArmCommand.HOLD))
        self.health.count("takeover_commands")

    def teardown(self) -> None:
        self._live_sub.undeclare()


def main(argv: list[str] | None = None) -> int:
    return run_service(SafetyService, argv)
