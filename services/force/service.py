"""force: ATI Net F/T over RDT -> ``force/wrench`` (tdacm.v1.WrenchStamped) at the sensor rate.

Start-up reads the calibration from the device (``/netftapi2.xml`` over HTTP, or READCALINFO over
TCP), never from config; then it starts RDT streaming (real-time, or buffered) and publishes every
record: counts -> ``F_ft`` (SI) -> optional 2nd-order Butterworth low-pass -> ``F_tip = Ad*_{T_tip_ft}
F_ft`` (paper eq. for f_n) when ``frame_id: tip``. The default ``frame_id: ft`` publishes what the
sim publishes (the controller core applies ``T_tip_ft`` itself), so sim, HIL and aircraft match.

With ``calibration_file`` (``ft.yaml`` from ``tdacm calibrate ft``) each sample first has the
sensor bias and the tool's gravity wrench subtracted (``tdacm.calibration.ft.compensate``), so
the bus carries the external wrench only. The sensor's orientation ``R_world_tip R_tip_ft``
comes from mocap (``orientation_source: mocap``: the pose of ``orientation_frame`` on
``mocap/pose``) or from the model (``model``: ``vehicle/state`` and the strains of ``arm/state``
through ``tdacm.model``'s kinematics of ``model_preset``, for a tip without markers). Until an
orientation is known, or when an input is older than ``orientation_stale_s``, the fault
``orientation_stale`` is active and the last orientation (none yet: bias only) is used;
``uncompensated`` counts those samples, ``arm_state_mismatch`` strains of the wrong count.

Health: counters ``records``, ``sequence_gaps`` (records lost, from ``rdt_sequence``),
``duplicates``, ``out_of_order``, ``sequence_resyncs``, ``ft_stalls``, ``malformed``,
``restarts``, ``biases``, ``uncompensated``; faults
``device_status`` (an error in the status word, decoded), ``device_warning`` (monitor latch),
``frozen_stream`` (``ft_sequence`` stopped while packets flow) and ``stream_lost`` (no record for
``stale_after_s``; the start request is re-sent every ``restart_period_s``, because the sensor
serves one client and the latest start wins). SIGUSR1 biases (tares) the sensor.
"""

from __future__ import annotations

import signal
import socket
import time
from pathlib import Path
from typing import Literal

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import Field

from schemas import arm_pb2, codec, force_pb2, vehicle_pb2
from services.force.netft import RdtLink, read_calibration
from services.runtime import Service, ServiceSettings, run_service
from tdacm.calibration import ft as ftcal
from tdacm.devices import ft_filter, netft_cal, rdt
from tdacm.errors import ConfigError, DecodeError
from tdacm.model.params import Pose
from tdacm.se3 import coAd

RESYNC_AFTER = 3
"""Consecutive records older than the last one that mean a restarted stream, not reordering."""


class ForceSettings(ServiceSettings):
    """Settings of the force service; the device's own defaults are in the descriptions."""

    host: str = Field("127.0.0.1", description="sensor address (ATI factory default 192.168.1.1)")
    rdt_port: int = Field(rdt.RDT_PORT, ge=1, le=65535, description="UDP RDT port")
    http_port: int = Field(rdt.HTTP_PORT, ge=1, le=65535, description="HTTP port (netftapi2.xml)")
    tcp_port: int = Field(rdt.TCP_PORT, ge=1, le=65535, description="TCP port (READCALINFO)")
    calibration_from: Literal["http", "tcp"] = "http"
    bind_host: str = Field("127.0.0.1", description="local address facing the sensor")
    bind_port: int = Field(0, ge=0, le=65535, description="local UDP port, 0 = any")
    buffered: bool = Field(False, description="buffered streaming (comrdtbsiz records/packet)")
    bias_on_start: bool = False
    frame_id: Literal["ft", "tip"] = Field(
        "ft", description="ft: as the sim publishes it (the controller applies T_tip_ft); "
        "tip: moved here with the co-adjoint")
    T_tip_ft: Pose = Field(Pose(quat_xyzw=(0.5, 0.5, 0.5, 0.5)),
                           description="F/T frame in the tip frame (same as SimParams.T_tip_ft)")
    lowpass_hz: float | None = Field(None, gt=0, description="Butterworth cutoff; None = off")
    rate_hz: float = Field(1000.0, gt=0, description="used only if the device does not say")
    stale_after_s: float = Field(0.1, gt=0, description="no record this long -> stream_lost")
    restart_period_s: float = Field(1.0, gt=0)
    stall_records: int = Field(50, ge=2, description="records with one ft_sequence -> frozen")
    connect_timeout_s: float = Field(10.0, gt=0)
    calibration_file: str | None = Field(
        None, description="ft.yaml (tdacm calibrate ft): subtract bias and tool weight; "
        "None = publish what the sensor reads")
    orientation_frame: str = Field(
        "tip", description="mocap/pose child frame whose rotation is R_world_tip "
        "(with calibration_file)")
    orientation_source: Literal["mocap", "model"] = Field(
        "mocap", description="with calibration_file: the tip's orientation from mocap/pose, "
        "or from vehicle/state + arm/state through the model's kinematics")
    orientation_stale_s: float = Field(0.1, gt=0, description="older pose -> orientation_stale")
    model_preset: str = Field("seed", description="orientation_source model: tdacm.model "
                              "preset whose strain basis arm/state uses")


class ForceService(Service[ForceSettings]):
    name = "force"
    settings_type = ForceSettings

    def setup(self) -> None:
        s = self.settings
        host = socket.gethostbyname(s.host)
        self.cal, cfg = read_calibration(s.calibration_from, host, s.http_port, s.tcp_port,
                                         s.connect_timeout_s)
        self.rate_hz = float(cfg.rdt_rate_hz) if cfg and cfg.rdt_rate_hz else s.rate_hz
        self.log.info("calibration from %s: %s (%s), %.0f Hz", s.calibration_from, self.cal,
                      cfg.product_name if cfg else "READCALINFO", self.rate_hz)
        self.coAd_tip_ft = coAd(s.T_tip_ft.matrix())
        self.ft_cal: ftcal.FtCalibration | None = None
        # (R_world_ft, monotonic s of arrival): one tuple, swapped whole, read by the RDT thread
        self.orientation: tuple[np.ndarray, float] | None = None
        if s.calibration_file is not None:
            if s.bias_on_start:
                raise ConfigError("force: bias_on_start tares the sensor in whatever "
                                  "orientation it starts in, which invalidates "
                                  "calibration_file's bias; use one or the other")
            try:
                self.ft_cal = ftcal.from_yaml(Path(s.calibration_file).read_text())
            except OSError as e:
                raise ConfigError(f"force: calibration_file: {e}") from None
            self.R_tip_ft = s.T_tip_ft.matrix()[:3, :3]
            self.log.info("tool load from %s: %.4f kg at %s m (ft)", s.calibration_file,
                          self.ft_cal.mass_kg, self.ft_cal.com_m.round(4).tolist())
            self.health.set_fault("orientation_stale", True, "no orientation yet")
            if s.orientation_source == "mocap":
                self.subscribe("mocap/pose", FrameTransforms, self.on_pose, queue=1)
            else:
                from tdacm.model import CoupledSystem, SimParams

                self.system = CoupledSystem(SimParams.preset(s.model_preset))
                self.model_state = self.system.initial_state()
                self.uav: tuple[np.ndarray, np.ndarray, float] | None = None
                self.q: tuple[np.ndarray, float] | None = None
                self.subscribe("vehicle/state", vehicle_pb2.VehicleState, self.on_vehicle,
                               queue=1)
                self.subscribe("arm/state", arm_pb2.ArmState, self.on_arm, queue=1)
        self.filt = ft_filter.butterworth_lowpass(s.lowpass_hz, self.rate_hz) if s.lowpass_hz else None
        self.filt_state: np.ndarray | None = None
        # batched, as the sim's: at 1-7 kHz an express sample per queue batch would leave a
        # lagging recorder 16 samples of slack (services/runtime/bus.py, Publisher)
        self.pub = self.publisher("force/wrench", force_pb2.WrenchStamped)
        self.link = RdtLink(host, s.rdt_port, s.bind_host, s.bind_port)
        self.last_seq: int | None = None
        self.backward = 0
        self.last_ft: int | None = None
        self.same_ft = 0
        # per-record work, done once: the status word's faults are set when it changes (its
        # text decoded then), frozen_stream on its edges; one message, refilled per record
        # (the publisher serialises it within put)
        self.last_status: int | None = None
        self.frozen = False
        self.lost = False
        self.plain = self.ft_cal is None and self.filt is None and s.frame_id == "ft"
        self.msg = force_pb2.WrenchStamped()
        self.msg.header.frame_id = s.frame_id
        self.bias_requested = s.bias_on_start
        signal.signal(signal.SIGUSR1, lambda *_: setattr(self, "bias_requested", True))
        self.spawn(self.rx_loop, "rdt-rx")

    def on_pose(self, msg: FrameTransforms) -> None:
        for tf in msg.transforms:
            if tf.child_frame_id == self.settings.orientation_frame:
                R_world_tip = codec.decode_rotation(tf.rotation)
                self.orientation = (R_world_tip @ self.R_tip_ft, time.monotonic())
                return

    def on_vehicle(self, m: vehicle_pb2.VehicleState) -> None:
        p, quat = codec.decode_pose(m.pose)
        n = float(np.linalg.norm(quat))
        if not n > 1e-9:
            self.health.count("bad_pose")
            return
        self.uav = (p, quat / n, time.monotonic())
        self.model_orientation()

    def on_arm(self, m: arm_pb2.ArmState) -> None:
        if len(m.q) != self.system.n_q:
            self.health.count("arm_state_mismatch")
            return
        self.q = (codec.decode_doubles(m, "q"), time.monotonic())
        self.model_orientation()

    def model_orientation(self) -> None:
        """R_world_ft from the newest UAV pose and strains (stamped by the older of the two)."""
        if self.uav is None or self.q is None:
            return
        st = self.system.state_from(self.model_state, p_w_uav=self.uav[0],
                                    quat_w_uav=self.uav[1], q=self.q[0])
        R_world_tip = self.system.pose(st, "tip")[:3, :3]
        self.orientation = (R_world_tip @ self.R_tip_ft, min(self.uav[2], self.q[1]))

    def compensate(self, F: np.ndarray) -> np.ndarray:
        """Subtract bias and tool weight (``ft.yaml``) at the newest mocap orientation."""
        assert self.ft_cal is not None
        o = self.orientation
        stale = o is None or time.monotonic() - o[1] > self.settings.orientation_stale_s
        self.health.set_fault("orientation_stale", stale,
                              "no orientation yet" if o is None else
                              f"{self.settings.orientation_source} orientation older than "
                              f"{self.settings.orientation_stale_s} s" if stale else "")
        if stale:
            self.health.count("uncompensated")
        if o is None:
            return F - self.ft_cal.bias
        return ftcal.compensate(self.ft_cal, o[0], F)

    # ---------------------------------------------------------------------------- RDT thread
    def start_stream(self) -> None:
        cmd = rdt.RdtCommand.START_BUFFERED if self.settings.buffered else \
            rdt.RdtCommand.START_REALTIME
        self.link.send(cmd, 0)
        self.last_seq = None          # rdt_sequence restarts at 1 with each start
        self.health.count("restarts")

    def rx_loop(self) -> None:
        try:
            self._rx_loop()
        finally:
            self.link.close()      # sends STOP, so the sensor does not stream to nobody

    def _rx_loop(self) -> None:
        s = self.settings
        self.start_stream()
        last_rx = last_start = time.monotonic()
        while not self.stopping.is_set():
            try:
                if self.bias_requested:
                    self.bias_requested = False
                    if self.ft_cal is not None:
                        self.log.warning("biasing the sensor shifts it away from "
                                         "calibration_file's bias: re-run tdacm calibrate ft")
                    self.link.send(rdt.RdtCommand.SET_BIAS)
                    self.health.count("biases")
                data = self.link.recv(min(s.stale_after_s, 0.05))
            except OSError as e:   # e.g. no route to the sensor: keep trying, say so
                self.health.count("socket_errors")
                self.lost = True
                self.health.set_fault("stream_lost", True, f"socket: {e}")
                self.stopping.wait(0.1)
                data = None
            now = time.monotonic()
            if data:
                last_rx = now
                if self.lost:
                    self.lost = False
                    self.health.set_fault("stream_lost", False)
                self.on_packet(data)
            elif now - last_rx > s.stale_after_s:
                self.lost = True
                self.health.set_fault("stream_lost", True,
                                      f"no RDT record for {now - last_rx:.2f} s")
                # re-start only a stream that is really gone (a restart resets rdt_sequence)
                if min(now - last_rx, now - last_start) > s.restart_period_s:
                    self.start_stream()
                    last_start = now

    def on_packet(self, data: bytes) -> None:
        stamp = self.clock.now_ns()
        try:
            records = rdt.unpack_records(data)
        except DecodeError:
            self.health.count("malformed")
            return
        period_ns = int(1e9 / self.rate_hz)
        for i, rec in enumerate(records):
            if not self.check_sequences(rec):
                continue
            self.publish(rec, stamp - (len(records) - 1 - i) * period_ns)

    def check_sequences(self, rec: rdt.RdtRecord) -> bool:
        """Count gaps, duplicates and reordering; False for a record that must be dropped."""
        if self.last_seq is not None:
            if (rec.rdt_sequence - self.last_seq) % rdt.U32 != 1:   # not the next one
                step = rdt.sequence_step(self.last_seq, rec.rdt_sequence)
                if step.kind is rdt.SeqKind.DUPLICATE:
                    self.health.count("duplicates")
                    return False
                if step.kind is rdt.SeqKind.BACKWARD:
                    self.backward += 1
                    if self.backward < RESYNC_AFTER:      # a reordered datagram: drop it
                        self.health.count("out_of_order")
                        return False
                    self.health.count("sequence_resyncs")  # a run: the stream restarted
                if step.kind is rdt.SeqKind.GAP:
                    self.health.count("sequence_gaps", step.missing)
            self.backward = 0
        self.last_seq = rec.rdt_sequence
        if rec.ft_sequence == self.last_ft:
            self.same_ft += 1
            self.health.count("ft_stalls")
        else:
            self.same_ft = 0
        self.last_ft = rec.ft_sequence
        frozen = self.same_ft >= self.settings.stall_records
        if frozen is not self.frozen or self.last_status is None:
            self.frozen = frozen
            self.health.set_fault("frozen_stream", frozen,
                                  f"ft_sequence stuck at {rec.ft_sequence}" if frozen else "")
        if rec.status != self.last_status:
            self.last_status = rec.status
            sev = rdt.classify_status(rec.status)
            detail = f"0x{rec.status:08X}: " + ", ".join(rdt.decode_status(rec.status))
            self.health.set_fault("device_status", sev is rdt.StatusSeverity.ERROR, detail)
            self.health.set_fault("device_warning", sev is rdt.StatusSeverity.WARN, detail)
        return True

    def publish(self, rec: rdt.RdtRecord, stamp_ns: int) -> None:
        w = netft_cal.counts_to_wrench_tuple(self.cal, rec.counts)
        if not self.plain:
            w = tuple(self.process(np.array(w)).tolist())
        m = self.msg
        m.header.stamp_ns = stamp_ns
        m.status, m.device_seq = rec.status, rec.rdt_sequence
        codec.encode_wrench_tuple(m.wrench, w)
        self.pub.put(m)
        self.health.count("records")

    def process(self, F: np.ndarray) -> np.ndarray:
        """Compensation, low-pass and the tip frame, as configured, on ``F_ft`` (6,) SI."""
        if self.ft_cal is not None:
            F = self.compensate(F)
        if self.filt is not None:
            if self.filt_state is None:
                self.filt_state = ft_filter.biquad_initial_state(self.filt, F)
            self.filt_state, F = ft_filter.biquad_step(self.filt, self.filt_state, F)
        if self.settings.frame_id == "tip":
            F = ft_filter.wrench_ft_to_tip(self.coAd_tip_ft, F)
        return F


def main(argv: list[str] | None = None) -> int:
    return run_service(ForceService, argv)
