"""``tdacm calibrate tendons``: tendon zero and pretension on the drives (docs/calibration.md).

    tdacm calibrate tendons [--config TENDONS.yaml] [--setting KEY=VALUE ...] \\
        [--speed-m-s 0.002] [--backoff-m 0.005] [--travel-m 0.03] [--timeout-s 60] \\
        [--knee-tension-n N] [--torque-limit-nm NM] [--straight-tol-deg 2] \\
        [--connect EP] --out tendons.yaml [--json]

It speaks CAN Simple to the drives itself (python-can, the interface of the tendons service's
settings: ``--config``/``--setting`` take that service's YAML and keys, so it finds the same
bus, nodes, directions and spool, and ``preload_tension`` is the pretension it sets), and the
tendons service must not run meanwhile (two masters on one bus fight; a set-point from another
client is a fault). Why not through the service: its taut keeping (``tension_min``) winds in
any slack tendon, which is exactly the knee this procedure must see.

Sequence: wait for a fresh ``safety/state`` OK (the actuators' fail-closed rule, docs/safety.md:
nothing moves without it, a HOLD or a stale state holds, FAILSAFE Estops); enable the axes as
the service does (watchdog first); pay every tendon out by ``--backoff-m``; then one at a
time wind it at ``--speed-m-s`` until its tension passes ``--knee-tension-n``, fit the knee
(:func:`tdacm.calibration.tendons.find_knee`) and pay it out again; move all tendons to their
knees (the zero: just taut, arm straight) and then to ``preload_tension`` together; check with
``mocap/pose`` (frames ``--tip-frame`` and ``--uav-frame``) that the arm is straight, when a
marker set on the tip is seen; write ``tendons.yaml`` (the tendons service's
``calibration_file``).

Faults (each holds every axis at its measured position, then exit 2, no file): a torque past
``--torque-limit-nm``, no knee within ``--travel-m``, a wind longer than ``--timeout-s``, a
motor error or lost heartbeat, another CAN master, no safety OK for ``--safety-wait-s``, the
pretension not reached, the arm not straight. The drives stay in closed loop at the hold after
exit; with the drives' watchdog on (``watchdog_timeout_s``) they disarm once it expires.

``--json`` keys: ``node_ids``, ``zero_rev`` (rev), ``stiffness_N_per_m``, ``slack_N`` (tension
level while slack: drive friction), ``fit_rms_N``, ``n_samples`` (per tendon),
``pretension_N`` (target), ``tension_N`` (measured there), ``pretension_pull_m`` (m from the
zero), ``straight`` (``{"bend_deg", "offset_m"}`` or null without a tip marker set),
``duration_s``, ``out``.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.cli.bustools import add_bus_args
from services.cli.calibrate_tendons_links import Drives, Observer
from services.runtime.health import Health
from services.runtime.settings import load_settings
from services.tendons.enable import AxisEnabler, MotorFeedback
from services.tendons.service import TendonsSettings
from tdacm import safety as sf
from tdacm.calibration import tendons as tc
from tdacm.devices import odrive as od
from tdacm.errors import CalibrationError

log = logging.getLogger("tdacm.calibrate")

LISTEN_S = 0.3
"""s the bus is watched for another master before anything is sent."""
SETTLE_S = 0.4
"""s a move is held before it is measured."""
HOLD_S = 0.5
"""s the hold is commanded on a fault before exit."""


class HoldError(CalibrationError):
    """A fault during the procedure: the axes hold, exit 2."""


class Procedure:
    """The calibration on ``drives``, gated by ``obs``; pulls in m from the start positions."""

    def __init__(self, s: TendonsSettings, args: argparse.Namespace, drives: Drives,
                 obs: Observer) -> None:
        self.s, self.a, self.d, self.obs = s, args, drives, obs
        self.n = len(s.node_ids)
        self.dirs = np.asarray(s.direction, dtype=float)
        self.period = 1.0 / s.rate_hz
        self.step_m = args.speed_m_s * self.period
        self.pos0 = np.zeros(self.n)
        self.sp = np.zeros(self.n)
        self.pretension = max(s.preload_tension, s.tension_min)
        self.knee_tension = args.knee_tension_n or max(1.5 * self.pretension,
                                                       self.pretension + 1.0)
        self.torque_limit = args.torque_limit_nm or s.tension_max * s.spool_radius
        if not self.knee_tension < s.tension_max:
            raise CalibrationError(f"--knee-tension-n {self.knee_tension:g} N: expected less "
                                   f"than tension_max {s.tension_max:g} N")
        if self.knee_tension * s.spool_radius >= self.torque_limit:  # the guard stops first
            log.warning("the knee tension %.3g N needs %.3g N m, past the torque limit %.3g N m:"
                        " a wind that goes taut will stop there, as a fault", self.knee_tension,
                        self.knee_tension * s.spool_radius, self.torque_limit)
        from tdacm.model.params import SimParams

        # the arm's geometry now: importing the model between two ticks would starve the drives'
        # watchdogs (they disarm after watchdog_timeout_s without a frame)
        model = SimParams.preset(s.model_preset)
        self.T_uav_base, self.arm_length = model.T_uav_base.matrix(), model.arm.length
        self.unsafe_since: float | None = None
        self.health = Health("calibrate")
        self.enabler = AxisEnabler(s, self.health, drives.send, self._mode)

    # -- one control period --------------------------------------------------------------------
    def _mode(self, i: int, mode: od.ControlMode, force: bool = False) -> None:
        self.d.send(i, "Set_Controller_Mode", Control_Mode=int(mode),
                    Input_Mode=int(od.InputMode.PASSTHROUGH))

    def measured(self) -> tuple[np.ndarray, np.ndarray, list[MotorFeedback], list[int]]:
        ms, seq = self.d.snapshot()
        pos = np.array([m.pos if m.pos is not None else np.nan for m in ms])
        pull = od.tendon_from_motor(1.0, self.s.spool_radius) * self.dirs * (pos - self.pos0)
        tension = self.dirs * np.array([m.torque for m in ms]) / self.s.spool_radius
        return pull, tension, ms, seq

    def _check(self, ms: list[MotorFeedback], now: float) -> None:
        s = self.s
        if self.d.foreign:
            raise HoldError(f"another CAN master commands node(s) {sorted(self.d.foreign)} (the "
                        f"tendons service?): stop it before calibrating")
        for node, m in zip(s.node_ids, ms, strict=True):
            if m.error:
                raise HoldError(f"node {node}: motor error {od.AxisError(m.error)!r}")
            if m.hb_mono is None or now - m.hb_mono > s.heartbeat_timeout_s:
                raise HoldError(f"node {node}: no heartbeat for {s.heartbeat_timeout_s} s")
            if m.pos is None:
                raise HoldError(f"node {node}: no encoder estimates")
            if abs(m.torque) > self.torque_limit:
                raise HoldError(f"node {node}: torque {m.torque:.3g} N m past the limit "
                            f"{self.torque_limit:.3g} N m (tension {m.torque / s.spool_radius:.1f}"
                            f" N)")

    def _gate(self, now: float) -> bool:
        """True while a fresh safety/state says OK; FAILSAFE Estops; a long hold is a fault."""
        d = self.obs.gate(self.s.safety_deadline_s)
        if d.fresh and d.level >= sf.Level.FAILSAFE:
            for i in range(self.n):
                self.d.send(i, "Estop")
            raise HoldError("safety/state FAILSAFE: Estop sent to every node")
        if d.fresh and d.level == sf.Level.OK:
            self.unsafe_since = None
            return True
        self.unsafe_since = now if self.unsafe_since is None else self.unsafe_since
        if now - self.unsafe_since > self.a.safety_wait_s:
            why = d.reason or f"level {d.level.name}"
            raise HoldError(f"no fresh safety/state OK for {self.a.safety_wait_s:g} s ({why}): the "
                        f"supervisor must run and say OK (docs/safety.md)")
        return False

    def _send_setpoints(self) -> None:
        rev = self.pos0 + self.dirs * self.sp / od.tendon_from_motor(1.0, self.s.spool_radius)
        for i in range(self.n):
            self.d.send(i, "Set_Input_Pos", Input_Pos=float(rev[i]), Vel_FF=0.0, Torque_FF=0.0)

    def tick(self) -> tuple[np.ndarray, np.ndarray, list[int], bool]:
        """Check, gate, send every set-point (which feeds the watchdogs), wait one period."""
        t0 = time.monotonic()
        pull, tension, ms, seq = self.measured()
        self._check(ms, t0)
        ok = self._gate(t0)
        self._send_setpoints()
        time.sleep(max(0.0, t0 + self.period - time.monotonic()))
        return pull, tension, seq, ok

    # -- moves ---------------------------------------------------------------------------------
    def move(self, target: np.ndarray, what: str) -> None:
        """Set-points to ``target`` (m) at the wind speed, while the gate says OK."""
        dist = float(np.max(np.abs(target - self.sp)))
        t_end = time.monotonic() + 3.0 * dist / self.a.speed_m_s + self.a.safety_wait_s + 5.0
        while True:
            _, _, _, ok = self.tick()
            if np.array_equal(self.sp, target):
                return
            if time.monotonic() > t_end:
                raise HoldError(f"{what}: not done by the deadline")
            if ok:
                self.sp = self.sp + np.clip(target - self.sp, -self.step_m, self.step_m)

    def settle(self, seconds: float) -> np.ndarray:
        """Hold for ``seconds``; the mean tension (N) of the second half."""
        t_end = time.monotonic() + seconds
        got = []
        while time.monotonic() < t_end:
            _, tension, _, _ = self.tick()
            if t_end - time.monotonic() < seconds / 2:
                got.append(tension)
        return np.mean(got, axis=0) if got else self.measured()[1]

    def wind(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Wind tendon i until its tension passes the knee tension; its (pull, tension)
        samples, one per torque report."""
        node = self.s.node_ids[i]
        limit = self.sp[i] + self.a.travel_m
        t_end = time.monotonic() + self.a.timeout_s
        xs: list[float] = []
        ts: list[float] = []
        last = -1
        while True:
            pull, tension, seq, ok = self.tick()
            if seq[i] != last:
                last = seq[i]
                xs.append(float(pull[i]))
                ts.append(float(tension[i]))
            if tension[i] >= self.knee_tension:
                return np.array(xs), np.array(ts)
            if self.sp[i] >= limit and abs(pull[i] - self.sp[i]) < 1e-4:
                raise HoldError(f"node {node}: no knee within {1e3 * self.a.travel_m:g} mm of "
                            f"travel: tension {tension[i]:.2f} N, expected "
                            f"{self.knee_tension:g} N (a loose tendon: take up its slack)")
            if time.monotonic() > t_end:
                raise HoldError(f"node {node}: wind timed out after {self.a.timeout_s:g} s at "
                            f"{tension[i]:.2f} N of the knee tension {self.knee_tension:g} N")
            if ok:
                self.sp[i] = min(self.sp[i] + self.step_m, limit)

    # -- the sequence --------------------------------------------------------------------------
    def enable(self) -> None:
        """Wait for safety OK, watch for another master, then enable every axis (the tendons
        service's sequence: watchdog, closed loop, retries) holding where it stands."""
        t_end = time.monotonic() + LISTEN_S
        while time.monotonic() < t_end or not self._gate(time.monotonic()):
            time.sleep(self.period)
            if self.d.foreign:
                self._check(self.d.snapshot()[0], time.monotonic())
        s = self.s
        t_end = time.monotonic() + s.enable_timeout_s * s.enable_retries + 10.0
        while True:
            now = time.monotonic()
            ms, _ = self.d.snapshot()
            closed = [self.enabler.step(i, m, now) for i, m in enumerate(ms)]
            for i, m in enumerate(ms):  # feed the watchdog while enabling: the measured pos
                if not closed[i] and self.enabler.axes[i].requested_at is not None \
                        and m.pos is not None:
                    self.d.send(i, "Set_Input_Pos", Input_Pos=m.pos, Vel_FF=0.0, Torque_FF=0.0)
            if all(closed):
                break
            if any(e.gave_up for e in self.enabler.axes) or now > t_end:
                faults = ", ".join(self.health.active_faults()) or "no heartbeat or encoder"
                raise HoldError(f"the axes did not all enter closed loop ({faults})")
            self._gate(now)
            time.sleep(self.period)
        ms, _ = self.d.snapshot()
        self.pos0 = np.array([float(m.pos) for m in ms])  # type: ignore[arg-type]
        for i in range(self.n):  # a drive found in closed loop keeps its mode: ours is position
            self._mode(i, od.ControlMode.POSITION_CONTROL)

    def set_pretension(self, knees: np.ndarray, k: np.ndarray) -> np.ndarray:
        """All tendons from their knees to the pretension together (the fitted stiffness, then
        one correction on the measured tension); the tensions reached (N)."""
        P = self.pretension
        self.move(knees.copy(), "to the zeros")
        target = knees + P / k
        self.move(target, "to the pretension")
        tension = self.settle(2 * SETTLE_S)
        target = target + (P - tension) / k
        self.move(target, "to the pretension")
        tension = self.settle(2 * SETTLE_S)
        tol = max(0.3, 0.15 * P)
        bad = [f"node {n}: {t:.2f} N" for n, t in zip(self.s.node_ids, tension, strict=True)
               if abs(t - P) > tol]
        if bad:
            raise HoldError(f"pretension {P:g} N not reached within {tol:.2g} N ({', '.join(bad)})")
        return tension

    def straight(self) -> dict[str, float] | None:
        """The straightness check from mocap (None, with a warning, without a tip marker set)."""
        a = self.a
        tip, uav = self.obs.pose(a.tip_frame, 1.0), self.obs.pose(a.uav_frame, 1.0)
        if tip is None:
            log.warning("no %s frame on %s: the straightness check is skipped (put a marker "
                        "set on the tip)", a.tip_frame, a.pose_topic)
            return None
        if uav is None:
            raise HoldError(f"{a.pose_topic} has {a.tip_frame} but not {a.uav_frame}: the arm base "
                        f"cannot be placed")
        T_base_tip = np.linalg.inv(uav @ self.T_uav_base) @ tip
        bend, offset = tc.straightness(T_base_tip, self.arm_length)
        if bend > a.straight_tol_deg or offset > a.straight_tol_m:
            raise HoldError(f"the arm is not straight at the pretension: bend {bend:.2f} deg, tip "
                        f"{1e3 * offset:.1f} mm off (limits {a.straight_tol_deg:g} deg, "
                        f"{1e3 * a.straight_tol_m:g} mm): a tendon's zero is off, or a tendon "
                        f"is caught")
        return {"bend_deg": bend, "offset_m": offset}

    def hold(self) -> None:
        """Every axis at its measured position for a moment (the hold a fault leaves)."""
        pull, _, _, _ = self.measured()
        self.sp = np.where(np.isfinite(pull), pull, self.sp)
        t_end = time.monotonic() + HOLD_S
        while time.monotonic() < t_end:
            self._send_setpoints()
            time.sleep(self.period)

    def run(self) -> dict[str, Any]:
        t0 = time.monotonic()
        self.enable()
        try:
            return self._calibrate(t0)
        except HoldError:
            self.hold()
            raise

    def _calibrate(self, t0: float) -> dict[str, Any]:
        a, s = self.a, self.s
        self.move(self.sp - a.backoff_m, "paying out")
        fits: list[tc.Knee] = []
        n_samples = []
        for i, node in enumerate(s.node_ids):
            x, T = self.wind(i)
            try:
                fits.append(tc.find_knee(x, T))
            except CalibrationError as e:
                raise HoldError(f"node {node}: {e}") from None
            n_samples.append(int(x.size))
            log.info("node %d: knee at %+.2f mm, %.0f N/m taut", node, 1e3 * fits[-1].x0,
                     fits[-1].stiffness_N_per_m)
            target = self.sp.copy()
            target[i] = fits[-1].x0 - a.backoff_m
            self.move(target, f"node {node}: paying out")
        knees = np.array([f.x0 for f in fits])
        k = np.array([f.stiffness_N_per_m for f in fits])
        tension = self.set_pretension(knees, k)
        pull, _, _, _ = self.measured()
        straight = self.straight()
        zero = self.pos0 + self.dirs * knees / od.tendon_from_motor(1.0, s.spool_radius)
        cal = tc.TendonCalibration(
            node_ids=tuple(s.node_ids), zero_rev=tuple(float(z) for z in zero),
            direction=tuple(s.direction), spool_radius=s.spool_radius,
            pretension_N=self.pretension,
            pretension_pull_m=tuple(float(v) for v in pull - knees),
            stiffness_N_per_m=tuple(float(v) for v in k))
        return {"calibration": cal, "result": {
            "node_ids": list(s.node_ids), "zero_rev": list(cal.zero_rev),
            "stiffness_N_per_m": list(cal.stiffness_N_per_m),
            "slack_N": [f.slack_N for f in fits], "fit_rms_N": [f.rms_N for f in fits],
            "n_samples": n_samples, "pretension_N": self.pretension,
            "tension_N": tension.tolist(), "pretension_pull_m": list(cal.pretension_pull_m),
            "straight": straight, "duration_s": time.monotonic() - t0, "out": str(a.out)}}


def tendons(args: argparse.Namespace) -> dict[str, Any]:
    """``tdacm calibrate tendons``: run the procedure, write ``--out``, return the JSON."""
    from services.cli.calibrate import _write_atomic

    s = load_settings(TendonsSettings, args.config, args.settings, environ={})
    if not (args.speed_m_s > 0 and args.backoff_m >= 0 and args.travel_m > 0):
        raise CalibrationError("expected --speed-m-s > 0, --backoff-m >= 0, --travel-m > 0")
    obs = Observer(args)
    try:
        drives = Drives(s)
        try:
            out = Procedure(s, args, drives, obs).run()
        finally:
            drives.close()
    finally:
        obs.close()
    _write_atomic(Path(args.out), tc.to_yaml(out["calibration"]))
    result: dict[str, Any] = out["result"]
    return result


def human(r: dict[str, Any]) -> str:
    lines = [f"tendons zeroed in {r['duration_s']:.1f} s, pretension {r['pretension_N']:g} N"]
    for i, node in enumerate(r["node_ids"]):
        lines.append(f"  node {node}: zero {r['zero_rev'][i]:+.5f} rev, "
                     f"{r['stiffness_N_per_m'][i]:.0f} N/m, {r['tension_N'][i]:.2f} N at "
                     f"{1e3 * r['pretension_pull_m'][i]:.2f} mm "
                     f"(fit rms {r['fit_rms_N'][i]:.3f} N)")
    st = r["straight"]
    lines.append("  straightness: no tip marker set, not checked" if st is None else
                 f"  straight: bend {st['bend_deg']:.2f} deg, tip "
                 f"{1e3 * st['offset_m']:.1f} mm off")
    lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    """The ``tendons`` subcommand of ``tdacm calibrate``."""
    t = sub.add_parser("tendons", help="tendon zero and pretension on the drives (CAN)")
    t.add_argument("--config", type=Path, help="the tendons service's settings YAML")
    t.add_argument("--setting", dest="settings", action="append", default=[],
                   metavar="KEY=VALUE", help="a tendons service setting (as tdacm run --set)")
    t.add_argument("--speed-m-s", type=float, default=0.002, help="wind speed (m/s)")
    t.add_argument("--backoff-m", type=float, default=0.005,
                   help="pay out this much before each wind (m)")
    t.add_argument("--travel-m", type=float, default=0.03, help="longest wind (m)")
    t.add_argument("--timeout-s", type=float, default=60.0, help="longest wind (s)")
    t.add_argument("--knee-tension-n", type=float, default=None,
                   help="a wind stops past this tension (N; default max(1.5 P, P + 1))")
    t.add_argument("--torque-limit-nm", type=float, default=None,
                   help="fault past this motor torque (N m; default tension_max * r)")
    t.add_argument("--safety-wait-s", type=float, default=5.0,
                   help="fault after this long without a fresh safety/state OK (s)")
    t.add_argument("--pose-topic", default="mocap/pose")
    t.add_argument("--tip-frame", default="tip")
    t.add_argument("--uav-frame", default="uav")
    t.add_argument("--straight-tol-deg", type=float, default=2.0)
    t.add_argument("--straight-tol-m", type=float, default=0.01)
    t.add_argument("--out", required=True, help="tendons.yaml to write")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    add_bus_args(t, "observer")
