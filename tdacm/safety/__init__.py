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

from tdacm.safety.gate import SAFETY_DEADLINE_S, SUPERVISOR_PERIOD_S, GateDecision, safety_gate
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
from tdacm.safety.supervisor import SafetySupervisor

__all__ = ["GONE_NOTE", "LINES", "MAX_REASONS", "RESTARTED", "SAFETY_DEADLINE_S",
           "SUPERVISOR_PERIOD_S", "VEHICLE", "WRENCH", "Decision", "GateDecision", "Level",
           "SafetyParams", "SafetySupervisor", "safety_gate"]
