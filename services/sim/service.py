"""The drop-in simulator: coupled UAV + tendon arm + wall, tendon motors, F/T, mocap and camera.

``tdacm run sim`` publishes what the hardware services publish (``camera/image``,
``camera/info``, ``force/wrench``, ``mocap/pose``, ``vehicle/state``, ``arm/state``, ``tf/frames``
(services/sim/frames.py)) plus ``sim/truth`` and ``clock``, and consumes ``vehicle/cmd`` and
``arm/cmd``; like the vehicle and tendon services it obeys ``safety/state`` (``obey_safety``).
Every topic name is a setting and every output can be switched off (rate 0), so
hardware-in-the-loop runs can replace any of them by the real device's service.

Threads: the **physics** thread steps :class:`tdacm.actuators.ActuatedPlant` at
``physics_hz`` and publishes the fast outputs; the **render** thread draws camera frames from
snapshots of the camera pose (so rendering and JPEG never stall physics; a frame that is not
done before the next is due is dropped and counted); the service loop runs the handlers and the
health monitor.

Pacing:

* ``realtime``: sim time follows wall time times ``real_time_factor``. A step that ends after
  the next one was due counts ``step_overruns``; if the sim falls behind by more than
  ``max_lag_s`` it does **not** silently slow down: it re-anchors, counts ``time_slips`` and
  raises the ``overrun`` fault (with the measured real-time factor) on its health topic.
* ``lockstep``: the sim advances only to the stamps of ``Clock`` messages on
  ``topics.clock_in`` (it then must not publish ``clock`` on the same topic itself).

Stamps: ``header.stamp_ns`` is the sim time at which the data was sensed: ``start_time_ns``
(default: the wall time at start in realtime, the first driving clock stamp in lockstep) plus
the model's time.
"""

from __future__ import annotations

import math
import threading
import time

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import arm_pb2, codec, force_pb2, safety_pb2, sim_pb2, vehicle_pb2
from services.runtime import IMAGE_CACHE, Service, run_service
from services.runtime.commands import only_safer
from services.runtime.safety_gate import SafetyGate
from services.sim import messages as mg
from services.sim.frames import frames_msg
from services.sim.settings import SimSettings
from tdacm.actuators import ActuatedPlant, DriveMode, PlantState, TendonDriveParams
from tdacm.errors import TdacmError
from tdacm.kinematic import KinematicParams, KinematicPlant
from tdacm.model.params import plant_basis
from tdacm.model.system import CoupledSystem
from tdacm.render import render
from tdacm.scene import RenderEffects, Scene, SceneParams, build_scene

_ARM_MODES: dict[int, DriveMode] = {
    arm_pb2.ArmCommand.HOLD: "hold", arm_pb2.ArmCommand.STRAIN_RATE: "strain_rate",
    arm_pb2.ArmCommand.TENDON_DISPLACEMENT: "displacement",
    arm_pb2.ArmCommand.TENDON_TENSION: "tension",
}


class SimService(Service[SimSettings]):
    name = "sim"
    settings_type = SimSettings

    def setup(self) -> None:
        st = self.settings
        self._build_plant()
        self.dt = 1.0 / st.physics_hz
        self.rng = np.random.default_rng(st.seed)
        self.cam = st.camera.intrinsics()
        self.scene = self._build_scene()
        self.render_rng = np.random.default_rng(st.scene.seed + 1)
        self._subscribe_inputs()
        self._declare_outputs()
        self._snap: tuple[int, np.ndarray] | None = None
        self._snap_cv = threading.Condition()
        self._rtf = 0.0
        self._slip_since_check = False
        self.every(1.0, self._monitor)
        self.spawn(self._physics_loop, "physics")
        if st.rates.camera > 0 and not self._sync_camera:
            self.spawn(self._render_loop, "render")
        self.log.info("sim: %s dynamics, basis %s, %d strain coordinates, physics %.0f Hz, "
                      "%s pacing x%g", st.dynamics, self._plant_label[1] or "of the preset",
                      self.plant.system.n_q, st.physics_hz, st.pacing, st.real_time_factor)

    def _build_plant(self) -> None:
        """The plant of ``dynamics`` (full or kinematic) at its initial state, its model entry
        points compiled."""
        st = self.settings
        self.params = st.sim_params()
        # what every sim/truth says it ran on (tdacm experiment score reports it)
        self._plant_label = (st.dynamics, plant_basis(st.dynamics, st.basis) or "")
        drive = TendonDriveParams(tendon_stiffness=self.params.arm.tendon_stiffness,
                                  n_tendons=len(self.params.arm.tendon_angles))
        system = CoupledSystem(self.params)
        self.plant: ActuatedPlant | KinematicPlant = (
            ActuatedPlant(system, drive) if st.dynamics == "full" else KinematicPlant(
                system, drive, KinematicParams(st.kinematic_uav_tau_s, st.kinematic_arm_tau_s)))
        self.ps = self.plant.initial(p_w_uav=st.initial_position, yaw=st.initial_yaw)
        # warm up (JIT) every model entry point the loop uses, before time starts to run
        warm = self.plant.step(self.ps, np.zeros(3), 0.0, 1.0 / st.physics_hz)
        self.plant.system.observe(warm.model, self.plant.inputs(warm))
        self.plant.system.mocap(warm.model, np.random.default_rng(0))
        self.plant.system.pose(warm.model, "uav")

    def _check_arm(self, m: arm_pb2.ArmCommand) -> str | None:
        """Why an arm/cmd is refused (its mode, or its number of values), or None."""
        n_t, n_q = self.plant.drive.n_tendons, self.plant.system.n_q
        mode = _ARM_MODES.get(m.mode)
        want = {"hold": None, "strain_rate": n_q}.get(mode or "", n_t)
        if mode is None:
            return f"unknown mode {m.mode}"
        if mode not in self.plant.modes:
            return f"{mode} is not simulated with dynamics={self.settings.dynamics}"
        if want is not None and len(m.values) != want:
            return f"{mode} needs {want} values, got {len(m.values)}"
        return None

    def _subscribe_inputs(self) -> None:
        """vehicle/cmd, arm/cmd and safety/state (polled by the physics thread), the lockstep clock."""
        st = self.settings
        t = st.topics
        # the commands and the supervisor's state are read by the physics thread, which takes
        # the newest of each at every step (polled: a 1 kHz command stream wakes no other thread)
        self.vcmd = self.subscribe(t.vehicle_cmd, vehicle_pb2.VehicleCommand, queue=1,
                                   dispatch="poll", newer_only=True, safe=only_safer)
        self.safety = (SafetyGate(self, st.safety_deadline_s, topic=t.safety, dispatch="poll")
                       if st.obey_safety else None)
        self.acmd = self.subscribe(t.arm_cmd, arm_pb2.ArmCommand, self._on_arm, queue=1,
                                   validate=self._check_arm, dispatch="poll", newer_only=True,
                                   safe=only_safer)
        self._polled = [sub for sub in (self.vcmd, self.safety and self.safety.sub, self.acmd)
                        if sub is not None]
        self._arm_new: tuple[DriveMode, np.ndarray] | None = None
        self._arm_lock = threading.Lock()
        self._target_ns: int | None = None
        self._advance = threading.Event()
        if st.pacing == "lockstep":
            self.subscribe(t.clock_in, sim_pb2.Clock, self._on_clock_in, queue=64)

    def _declare_outputs(self) -> None:
        """The publishers, each with its decimation of the physics rate, and the camera's."""
        st = self.settings
        t, r = st.topics, st.rates
        # the F/T is batched, not express: an express sample takes a whole Zenoh batch and a
        # link queue holds 16, so a recorder 16 samples behind lost F/T samples; batched (1 ms)
        # it gets 16 x 64 KB of slack, for at most 1 ms per hop (and fewer wake-ups: less CPU)
        self.pubs = {
            "force": (r.force, self.publisher(t.force, force_pb2.WrenchStamped)),
            "mocap": (r.mocap, self.publisher(t.mocap, FrameTransforms)),
            "frames": (r.frames, self.publisher(t.frames, FrameTransforms)),
            "vehicle_state": (r.vehicle_state, self.publisher(t.vehicle_state,
                                                              vehicle_pb2.VehicleState)),
            "arm_state": (r.arm_state, self.publisher(t.arm_state, arm_pb2.ArmState)),
            "truth": (r.truth, self.publisher(t.truth, sim_pb2.SimTruth)),
            "clock": (r.clock, self.publisher(t.clock, sim_pb2.Clock, express=True)),
            "camera": (r.camera, None),
        }
        self.decim = {k: max(1, round(st.physics_hz / rate)) for k, (rate, _) in self.pubs.items()
                      if rate > 0}
        cs = st.camera
        self._enc_params = [cv2.IMWRITE_JPEG_QUALITY, cs.jpeg_quality] if cs.format == "jpeg" else []
        self._ext = ".jpg" if cs.format == "jpeg" else ".png"
        self._sync_camera = st.pacing == "lockstep" and st.lockstep_sync_camera
        if r.camera > 0:
            self.img_pub = self.publisher(t.camera_image, CompressedImage, cache=IMAGE_CACHE)
            self.info_pub = self.publisher(t.camera_info, CameraCalibration)

    # ------------------------------------------------------------------ scene and camera
    def _build_scene(self) -> Scene:
        sc, wall = self.settings.scene, self.params.wall
        center = sc.triangle_center
        n = np.asarray(wall.normal)
        o = np.asarray(wall.point)
        x = np.cross([0.0, 0.0, 1.0], n)
        x /= np.linalg.norm(x)
        y = np.cross(n, x)
        if center == "auto":  # where the optical axis of the initial camera meets the wall
            obs = self.plant.system.observe(self.ps.model)
            c, z = obs.T_w_cam[:3, 3], obs.T_w_cam[:3, 2]
            den = float(n @ z)
            s = float(n @ (o - c)) / den if abs(den) > 1e-9 else -1.0
            hit = c + max(s, 0.0) * z
            center = (float((hit - o) @ x), float((hit - o) @ y))
        cu, cv = center
        fx = RenderEffects(noise_sigma=sc.noise_sigma,
                           blur_sigma_px=(sc.blur_sigma_px, sc.blur_sigma_px))
        p = SceneParams(
            wall_origin_w=tuple(wall.point), wall_normal_w=tuple(wall.normal),
            extent_m=(cu - 1.0, cu + 1.0, cv - 1.0, cv + 1.0), px_per_m=sc.px_per_m,
            triangle_side_m=sc.triangle_side_m, triangle_center=(cu, cv),
            triangle_style=sc.triangle_style, tags=sc.tags, tag_size_m=sc.tag_size_m,
            texture_amplitude=sc.texture_amplitude, distractor_lines=sc.distractor_lines,
            distractor_rects=sc.distractor_rects, occluders=sc.occluders, color=sc.color,
            effects=fx)
        return build_scene(p, np.random.default_rng(sc.seed))

    def _render_loop(self) -> None:
        while not self.stopping.is_set():
            with self._snap_cv:
                if self._snap is None:
                    self._snap_cv.wait(0.1)
                snap, self._snap = self._snap, None
            if snap is None:
                continue
            self._render_publish(*snap)

    def _render_publish(self, t_ns: int, T_w_cam: np.ndarray) -> None:
        cs = self.settings.camera
        t0 = time.perf_counter()
        img = render(self.scene, self.cam, T_w_cam, self.render_rng)
        ok, buf = cv2.imencode(self._ext, img, self._enc_params)
        if not ok:
            self.health.count("encode_errors")
            return
        self.img_pub.put(mg.image_msg(t_ns, buf.tobytes(), cs.format))
        self.info_pub.put(mg.camera_info_msg(t_ns, self.cam))
        self.health.count("camera_frames")
        self.health.count("render_us", int((time.perf_counter() - t0) * 1e6))

    # --------------------------------------------------------------------------- inputs
    def _on_arm(self, m: arm_pb2.ArmCommand) -> None:
        with self._arm_lock:
            self._arm_new = (_ARM_MODES[m.mode], codec.decode_doubles(m, "values"))

    def _on_clock_in(self, m: sim_pb2.Clock) -> None:
        if self._target_ns is not None and m.header.stamp_ns < self._target_ns:
            self.health.count("clock_in_backwards")
            return
        self._target_ns = m.header.stamp_ns
        self._advance.set()

    def _safety_level(self) -> int:
        """The supervisor's level while fresh, HOLD when missing or stale (fail closed), OK
        when the sim does not obey it (``obey_safety`` false)."""
        if self.safety is None:
            return safety_pb2.SafetyState.OK
        return int(self.safety.decide().level)

    def _vehicle_setpoint(self) -> tuple[np.ndarray, float]:
        level = self._safety_level()
        sm = None if self.safety is None else self.safety.sub.latest  # its retreat direction
        if sm is not None and level == safety_pb2.SafetyState.RETREAT:
            d = codec.decode_vector3(sm.retreat_direction, finite=False)
            n = float(np.linalg.norm(d))
            return (self.settings.retreat_speed * d / n if n > 1e-9 else np.zeros(3)), 0.0
        if level != safety_pb2.SafetyState.OK:
            return np.zeros(3), 0.0
        m = self.vcmd.latest
        if m is None or m.hold:
            return np.zeros(3), 0.0
        if self.vcmd.age_s() > self.settings.vehicle_cmd_timeout_s:
            if not self._vcmd_timed_out:
                self._vcmd_timed_out = True
                self.health.count("vehicle_cmd_timeouts")
            return np.zeros(3), 0.0
        self._vcmd_timed_out = False
        v = codec.decode_vector3(m.velocity, finite=False)
        if m.frame == vehicle_pb2.VehicleCommand.BODY:  # yaw-aligned FLU -> world
            x, y, z, w = (float(c) for c in self.ps.model.quat_w_uav)
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            c, s = math.cos(yaw), math.sin(yaw)
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        return v, float(m.yaw_rate)

    _vcmd_timed_out = False

    def _apply_arm(self, ps: PlantState) -> PlantState:
        with self._arm_lock:
            new, self._arm_new = self._arm_new, None
        if self._safety_level() != safety_pb2.SafetyState.OK:
            if self._arm_mode != "hold" or new is not None:  # the supervisor holds the tendons
                self._arm_mode = "hold"
                self.health.count("safety_holds")
                return self.plant.command(ps, "hold", np.zeros(0), self.dt)
            return ps
        if new is not None:
            self._arm_mode, self._arm_values = new
            return self.plant.command(ps, self._arm_mode, self._arm_values, self.dt)
        if self._arm_mode == "strain_rate":
            if self.acmd.age_s() > self.settings.arm_cmd_timeout_s:
                self.health.count("arm_cmd_timeouts")
                self._arm_mode = "hold"
                return self.plant.command(ps, "hold", np.zeros(0), self.dt)
            return self.plant.command(ps, "strain_rate", self._arm_values, self.dt)
        return ps

    _arm_mode: DriveMode = "hold"
    _arm_values: np.ndarray = np.zeros(0)

    # -------------------------------------------------------------------------- physics
    def _publish(self, ps: PlantState, t_ns: int) -> None:
        k, d, P = ps.step, self.decim, self.pubs
        due = [name for name, n in d.items() if k % n == 0]
        if not due:
            return
        if due == ["force"]:  # the F/T alone at the physics rate: its reading, not all sensors
            self._put_wrench(self.plant.system.ft_wrench(ps.model), t_ns, k)
            return
        obs = self.plant.system.observe(ps.model, self.plant.inputs(ps))
        bias = np.asarray(self.params.sensors.ft_bias)
        if "force" in due:
            self._put_wrench(obs.F_ft, t_ns, k)
        if "mocap" in due:
            P["mocap"][1].put(mg.mocap_msg(t_ns, self.plant.system.mocap(ps.model, self.rng)))
        if "frames" in due:
            P["frames"][1].put(frames_msg(t_ns, obs))
        if "vehicle_state" in due:
            P["vehicle_state"][1].put(mg.vehicle_state_msg(t_ns, obs))
        if "arm_state" in due:
            P["arm_state"][1].put(mg.arm_state_msg(t_ns, ps))
        if "truth" in due:
            truth = mg.truth_msg(t_ns, ps, obs, obs.F_ft - bias, self._rtf)
            truth.dynamics, truth.basis = self._plant_label
            P["truth"][1].put(truth)
        if "clock" in due:
            P["clock"][1].put(mg.clock_msg(t_ns, self.settings.real_time_factor))
        if "camera" in due and self._sync_camera:
            self._render_publish(t_ns, obs.T_w_cam)
        elif "camera" in due:
            with self._snap_cv:
                if self._snap is not None:
                    self.health.count("camera_frames_dropped")
                self._snap = (t_ns, obs.T_w_cam.copy())
                self._snap_cv.notify()

    def _put_wrench(self, F_ft: np.ndarray, t_ns: int, k: int) -> None:
        sp = self.params.sensors
        noise = np.concatenate([self.rng.normal(0.0, sp.ft_torque_noise, 3),
                                self.rng.normal(0.0, sp.ft_force_noise, 3)])
        self.pubs["force"][1].put(mg.wrench_msg(t_ns, F_ft + noise, k))

    def _one_step(self, t0_ns: int) -> bool:
        for sub in self._polled:
            self.handle_pending(sub)
        try:
            ps = self._apply_arm(self.ps)
            v, yaw_rate = self._vehicle_setpoint()
            ps = self.plant.step(ps, v, yaw_rate, self.dt)
        except (TdacmError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # a failed step must be seen: hold the last state and raise the fault
            self.health.set_fault("diverged", True, f"{type(exc).__name__}: {exc}")
            self.log.error("model step failed at step %d: %s", self.ps.step, exc)
            return False
        self.ps = ps
        self._publish(ps, t0_ns + ps.model.t_ns)
        return True

    def _physics_loop(self) -> None:
        st = self.settings
        if st.pacing == "lockstep":
            return self._lockstep_loop()
        t0_ns = time.time_ns() if st.start_time_ns is None else st.start_time_ns
        self._publish(self.ps, t0_ns)
        period = self.dt / st.real_time_factor
        wall0 = time.perf_counter()
        k0 = self.ps.step
        self._window = (time.perf_counter(), self.ps.model.t_ns)
        burst = st.steps_per_wake
        while not self.stopping.is_set():
            due = wall0 + (self.ps.step - k0 + 1) * period
            # a burst starts when its last step is due: late by < burst steps, never early
            need = due + (burst - 1) * period * ((self.ps.step - k0) % burst == 0)
            now = time.perf_counter()
            if now < need:
                time.sleep(min(need - now, 0.01))
                continue
            if not self._one_step(t0_ns):
                self.stopping.wait()
                return None
            late = time.perf_counter() - (due + burst * period)
            if late > 0:
                self.health.count("step_overruns")
            if late > st.max_lag_s:  # never slow down silently: re-anchor and say so
                wall0 += late
                self.health.count("time_slips")
                self._slip_since_check = True
        return None

    def _lockstep_loop(self) -> None:
        t0_ns: int | None = self.settings.start_time_ns
        while not self.stopping.is_set():
            if not self._advance.wait(0.1):
                continue
            self._advance.clear()
            target = self._target_ns
            if target is None:
                continue
            if t0_ns is None:
                t0_ns = target
                self._publish(self.ps, t0_ns)
            while t0_ns + self.ps.model.t_ns + round(self.dt * 1e9) <= target:
                if self.stopping.is_set():
                    return
                if not self._one_step(t0_ns):
                    self.stopping.wait()
                    return

    # -------------------------------------------------------------------------- monitor
    _window: tuple[float, int] = (0.0, 0)
    _steps_reported = 0

    def _monitor(self, now_ns: int) -> None:
        w0, s0 = self._window
        w1, s1 = time.perf_counter(), self.ps.model.t_ns
        if w0 > 0 and w1 > w0:
            self._rtf = (s1 - s0) * 1e-9 / (w1 - w0)
        self._window = (w1, s1)
        steps = self.ps.step
        self.health.count("steps", steps - self._steps_reported)
        self._steps_reported = steps
        st = self.settings
        if st.pacing == "realtime" and w0 > 0:
            slow = self._rtf < 0.9 * st.real_time_factor
            active = slow or self._slip_since_check
            self.health.set_fault("overrun", active,
                                  f"real-time factor {self._rtf:.3f} of {st.real_time_factor:g}"
                                  f" requested; {self.health.counter('time_slips')} time slips"
                                  if active else "")
        self._slip_since_check = False


def main(argv: list[str] | None = None) -> int:
    return run_service(SimService, argv)
