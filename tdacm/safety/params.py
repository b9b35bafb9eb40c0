"""The supervisor's vocabulary: the input topics, its levels, its thresholds and its decision.

:mod:`tdacm.safety` (the package docstring) says what each threshold means for the run.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tdacm.buckling import BucklingParams
from tdacm.errors import ConfigError

LINES, WRENCH, VEHICLE = "vision/lines", "force/wrench", "vehicle/state"
MAX_REASONS = 16
RESTARTED = "supervisor_restarted"
"""Cause a restarted supervisor starts latched with (only the operator's reset clears it)."""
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
