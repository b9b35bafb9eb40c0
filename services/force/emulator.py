"""ATI Net F/T emulator: RDT over UDP, ``/netftapi2.xml`` over HTTP, READCALINFO over TCP.

Faithful to the device where a client can see it (byte layouts in :mod:`tdacm.devices.rdt`):

- one streaming client; the latest start request wins (the stream moves to its address);
- ``rdt_sequence`` restarts at 1 on each start; ``ft_sequence`` counts the internal 7 kHz samples;
- a non-zero sample count stops the stream after that many records; buffered streaming packs
  ``buffer_records`` records into each packet;
- software bias (0x0042) zeroes the current reading; reset latch (0x0041) clears the monitor latch;
- output up to 7 kHz, paced on an absolute schedule with catch-up bursts, so the average rate holds
  when the process is descheduled (counted as ``bursts``/``late_records`` in ``/tdacm/stats``).

Test hooks live under ``/tdacm/`` on the HTTP port (never on a real device;
:mod:`services.force.emulator_http` routes them):
``/tdacm/fault?status=0x80020000&drop=0.1&freeze=1&stuck=1&mute=1`` (any subset; ``clear=1`` resets
them and the software bias; ``freeze`` holds the reading *and* ``ft_sequence``, what the force
service's ``frozen_stream`` sees; ``stuck`` holds the reading exactly while both sequences advance,
a stuck gauge or ADC that only the values show: the supervisor's stuck-at check, tdacm/guards.py),
``/tdacm/wrench?tx=..&ty=..&tz=..&fx=..&fy=..&fz=..`` (SI, in ``ft``) and ``/tdacm/stats`` (JSON).

``source: bus`` serves ``sim/truth.wrench_ft`` for hardware-in-the-loop (see :func:`main`);
with ``bus_input: tool`` it serves instead a sensor carrying a tool at rest: ``tool_bias`` plus
the weight of ``tool_mass_kg`` at ``tool_com_m`` (ft), oriented by the ``tool_frame`` pose on
``mocap/pose`` times ``T_tip_ft`` (what ``tdacm calibrate ft --from-bus`` is tested against).
Binds loopback by default; port 0 picks free ports; the ports are printed as one JSON line.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.server import ThreadingHTTPServer
from typing import Literal

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import Field

from schemas import codec, common_pb2, force_pb2, sim_pb2
from services.force.emulator_http import make_handler
from services.runtime import Service, ServiceSettings
from services.runtime.emulator import emulator_main, until_stopped
from tdacm.calibration import ft as ftcal
from tdacm.devices import netft_cal, rdt
from tdacm.errors import ConfigError, DecodeError
from tdacm.model.params import Pose

log = logging.getLogger("force.emulator")

NOISE_BLOCK = 256
"""Records' noise drawn per call of the generator (the same stream as one draw per record)."""


class NetFTEmulatorSettings(ServiceSettings):
    """Settings of the Net F/T emulator (``--config FILE.yaml``, ``--set key=value``)."""

    host: str = "127.0.0.1"
    rdt_port: int = Field(0, ge=0, le=65535, description="UDP RDT port (device: 49152)")
    tcp_port: int = Field(0, ge=0, le=65535, description="TCP command port (device: 49151)")
    http_port: int = Field(0, ge=0, le=65535, description="HTTP port (device: 80)")
    rate_hz: int = Field(1000, ge=1, le=rdt.INTERNAL_RATE_HZ, description="comrdtrate")
    buffer_records: int = Field(1, ge=1, le=rdt.MAX_BUFFERED_RECORDS, description="comrdtbsiz")
    product_name: str = "Net F/T (tdacm emulator, Nano17)"
    serial: str = "FT-EMU-0001"
    counts_per_force: int = Field(1_000_000, gt=0, description="cfgcpf, counts per force unit")
    counts_per_torque: int = Field(1_000, gt=0, description="cfgcpt, counts per torque unit")
    force_unit: str = "N"
    torque_unit: str = "N-mm"
    source: Literal["constant", "sine", "bus"] = "constant"
    wrench: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        description="[tx ty tz (N m); fx fy fz (N)] in ft, constant source / sine amplitude",
    )
    sine_hz: float = Field(1.0, gt=0)
    noise_counts: float = Field(0.0, ge=0, description="Gaussian noise, std in counts")
    seed: int = 0
    status: int = Field(0, ge=0, lt=1 << 32, description="initial status word fault bits")
    drop: float = Field(0.0, ge=0, le=1, description="fraction of packets dropped")
    max_burst: int = Field(64, ge=1, description="most records sent at once to catch up")
    bus_input: Literal["truth", "wrench", "tool"] = Field(
        "truth", description="bus source: sim/truth.wrench_ft, or a WrenchStamped topic in ft "
        "(the sim's own sensor model, with topics.force remapped, e.g. to sim/force/wrench), or "
        "tool: bias + a tool's weight at the mocap/pose orientation")
    bus_topic: str | None = Field(None, description="default sim/truth, sim/force/wrench or "
                                  "mocap/pose")
    tool_bias: list[float] = Field(default_factory=lambda: [0.0] * 6,
                                   description="tool: sensor bias [tx ty tz (N m); fx fy fz (N)]")
    tool_mass_kg: float = Field(0.0, ge=0, description="tool: mass below the sensor")
    tool_com_m: list[float] = Field(default_factory=lambda: [0.0] * 3,
                                    description="tool: centre of mass in ft (m)")
    tool_frame: str = Field("tip", description="tool: mocap/pose child frame of the tip")
    T_tip_ft: Pose = Field(Pose(quat_xyzw=(0.5, 0.5, 0.5, 0.5)),
                           description="tool: F/T frame in the tip frame (as the force service)")

    def calibration(self) -> netft_cal.Calibration:
        return netft_cal.Calibration(self.counts_per_force, self.counts_per_torque,
                               self.force_unit, self.torque_unit)


class NetFTEmulator:
    """The device: three sockets, one pacing thread. ``start()``, then ``close()``."""

    def __init__(self, settings: NetFTEmulatorSettings) -> None:
        if len(settings.wrench) != 6:
            raise ConfigError(f"wrench must have 6 values, got {len(settings.wrench)}")
        self.s = settings
        self.cal = settings.calibration()
        self._lock = threading.Lock()
        self._rng = np.random.default_rng(settings.seed)
        # the noise in blocks of the same stream (one normal() call per NOISE_BLOCK records);
        # the drop decisions from their own, so the noise does not depend on injected faults
        self._drop_rng = np.random.default_rng([settings.seed, 1])
        self._noise: list[list[int]] = []
        self._wrench = np.asarray(settings.wrench, dtype=np.float64)
        self._source_fn: Callable[[float], np.ndarray] | None = None
        self._bias: tuple[int, ...] = (0,) * 6
        self._fault_status = settings.status
        self._drop = settings.drop
        self._freeze = False
        self._stuck = False
        self._stuck_counts: tuple[int, ...] | None = None
        self._mute = False
        self._frozen: tuple[tuple[int, ...], int] | None = None
        self._client: tuple[str, int] | None = None
        self._streaming = False
        self._mode = rdt.RdtCommand.START_REALTIME
        self._remaining = 0          # 0 = infinite
        self._rdt_seq = 0
        self._sent = 0               # records due and handled since start
        self._t_start = 0.0
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.stats = {"records": 0, "packets": 0, "dropped": 0, "bursts": 0, "late_records": 0,
                      "resyncs": 0, "starts": 0, "stops": 0, "biases": 0, "latch_resets": 0,
                      "bad_requests": 0, "calinfo": 0, "http": 0}
        self._t0 = time.monotonic()
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind((settings.host, settings.rdt_port))
        self.udp.settimeout(0.1)
        self.tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.tcp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.tcp.bind((settings.host, settings.tcp_port))
        self.tcp.listen(4)
        self.tcp.settimeout(0.1)
        self.http = ThreadingHTTPServer((settings.host, settings.http_port), make_handler(self))
        self.http.daemon_threads = True
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ ports and lifecycle
    @property
    def ports(self) -> dict[str, int]:
        return {"rdt_port": self.udp.getsockname()[1], "tcp_port": self.tcp.getsockname()[1],
                "http_port": self.http.server_address[1]}

    def start(self) -> NetFTEmulator:
        for target in (self._rx_loop, self._tx_loop, self._tcp_loop, self._serve_http):
            t = threading.Thread(target=target, name=f"netft-{target.__name__}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _serve_http(self) -> None:
        self.http.serve_forever(poll_interval=0.05)

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self.http.shutdown()
        for t in self._threads:
            t.join(timeout=2.0)
        self.http.server_close()
        self.udp.close()
        self.tcp.close()

    def set_source(self, fn: Callable[[float], np.ndarray] | None) -> None:
        """Use ``fn(t) -> F_ft`` (6,) SI as the wrench source (bus mode); None = settings."""
        with self._lock:
            self._source_fn = fn

    # ------------------------------------------------------------------ signal
    def _true_wrench(self, t: float) -> np.ndarray:
        if self._source_fn is not None:
            return self._source_fn(t)
        if self.s.source == "sine":
            return self._wrench * math.sin(2 * math.pi * self.s.sine_hz * t)
        return self._wrench

    def _raw_counts(self, t: float) -> tuple[int, ...]:
        """Counts of the true wrench at ``t`` plus the noise, rounded, before bias and clipping
        (plain ints: numpy's per-call cost is most of a 1 kHz record otherwise)."""
        c = netft_cal.wrench_to_counts(self.cal, self._true_wrench(t))
        if self.s.noise_counts <= 0:
            return c
        if not self._noise:
            block = self._rng.normal(0.0, self.s.noise_counts, (NOISE_BLOCK, 6))
            self._noise = np.rint(block).astype(np.int64).tolist()[::-1]
        n = self._noise.pop()
        return tuple(a + b for a, b in zip(c, n, strict=True))

    def _ft_sequence(self, now: float) -> int:
        return int((now - self._t0) * rdt.INTERNAL_RATE_HZ) % rdt.U32

    def _make_record(self, t_sample: float) -> rdt.RdtRecord:
        """The record of the internal sample taken at ``t_sample`` (monotonic s)."""
        now = t_sample
        self._rdt_seq = (self._rdt_seq + 1) % rdt.U32
        status = self._fault_status
        if status:
            status |= rdt.STATUS_SUMMARY
        bias = self._bias
        if self._freeze:
            if self._frozen is None:
                counts = self._raw_counts(now - self._t0)
                self._frozen = (tuple(a - b for a, b in zip(counts, bias, strict=True)),
                                self._ft_sequence(now))
            counts_t, ft_seq = self._frozen
        else:
            self._frozen = None
            lo, hi = rdt.INT32_MIN, rdt.INT32_MAX
            counts_t = tuple(min(hi, max(lo, a - b))
                             for a, b in zip(self._raw_counts(now - self._t0), bias, strict=True))
            ft_seq = self._ft_sequence(now)
            if self._stuck:  # the reading stays, noise included; the sequences go on
                if self._stuck_counts is None:
                    self._stuck_counts = counts_t
                counts_t = self._stuck_counts
            else:
                self._stuck_counts = None
        return rdt.RdtRecord(self._rdt_seq, ft_seq, status, counts_t)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ RDT commands
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.udp.recvfrom(64)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                req = rdt.unpack_request(data)
            except DecodeError as e:
                self.stats["bad_requests"] += 1
                log.debug("bad RDT request from %s: %s", addr, e)
                continue
            self._command(req, addr)

    def _command(self, req: rdt.RdtRequest, addr: tuple[str, int]) -> None:
        cmd = req.command
        with self._lock:
            if cmd in (rdt.RdtCommand.START_REALTIME, rdt.RdtCommand.START_BUFFERED):
                self._client = addr            # the latest start wins
                self._mode = rdt.RdtCommand(cmd)
                self._remaining = req.sample_count
                self._rdt_seq = 0
                self._sent = 0
                self._t_start = time.monotonic()
                self._streaming = True
                self.stats["starts"] += 1
                self._wake.set()
            elif cmd == rdt.RdtCommand.STOP:
                self._streaming = False
                self.stats["stops"] += 1
            elif cmd == rdt.RdtCommand.SET_BIAS:
                self._bias = self._raw_counts(time.monotonic() - self._t0)
                self.stats["biases"] += 1
            elif cmd == rdt.RdtCommand.RESET_LATCH:
                self._fault_status &= ~rdt.STATUS_MONITOR_LATCH
                self.stats["latch_resets"] += 1
            else:
                self.stats["bad_requests"] += 1

    # ------------------------------------------------------------------ pacing
    def _tx_loop(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                streaming, t_start, rate = self._streaming, self._t_start, self.s.rate_hz
            if not streaming:
                self._wake.wait(0.05)
                self._wake.clear()
                continue
            now = time.monotonic()
            due = int((now - t_start) * rate) + 1 - self._sent
            if due <= 0:
                next_t = t_start + self._sent / rate
                time.sleep(max(0.0, min(next_t - now, 0.01)))
                continue
            if due > 1:
                self.stats["bursts"] += 1
                self.stats["late_records"] += due - 1
            if due > 10 * self.s.max_burst:   # hopelessly behind: resynchronise the schedule
                self.stats["resyncs"] += 1
                with self._lock:
                    self._sent += due - self.s.max_burst
                due = self.s.max_burst
            self._send(min(due, self.s.max_burst))

    def _send(self, n_records: int) -> None:
        bsiz = self.s.buffer_records if self._mode == rdt.RdtCommand.START_BUFFERED else 1
        with self._lock:
            client = self._client
            for _ in range(max(1, n_records // bsiz) if bsiz > 1 else n_records):
                if not self._streaming:
                    return
                n = bsiz
                if self._remaining:
                    n = min(n, self._remaining)
                # each record is the internal sample of its scheduled time, even in a burst
                rate = self.s.rate_hz
                packet = b"".join(
                    rdt.pack_record(self._make_record(self._t_start + (self._sent + i) / rate))
                    for i in range(n))
                self._sent += n
                if self._remaining:
                    self._remaining -= n
                    if self._remaining == 0:
                        self._streaming = False
                if self._mute:
                    continue
                if self._drop and self._drop_rng.random() < self._drop:
                    self.stats["dropped"] += 1
                    continue
                if client is None:
                    continue
                try:
                    self.udp.sendto(packet, client)
                except OSError as e:       # the client went away: keep serving the schedule
                    log.debug("sendto %s failed: %s", client, e)
                    continue
                self.stats["packets"] += 1
                self.stats["records"] += n

    # ------------------------------------------------------------------ TCP READCALINFO
    def _tcp_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.tcp.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(target=self._tcp_client, args=(conn,), daemon=True).start()

    def _tcp_client(self, conn: socket.socket) -> None:
        conn.settimeout(2.0)
        with conn:
            buf = b""
            while not self._stop.is_set():
                try:
                    chunk = conn.recv(rdt.CALINFO_REQUEST_SIZE - len(buf))
                except (TimeoutError, OSError):
                    return
                if not chunk:
                    return
                buf += chunk
                if len(buf) < rdt.CALINFO_REQUEST_SIZE:
                    continue
                cmd, buf = buf[0], b""
                if cmd == rdt.TCP_READCALINFO:
                    self.stats["calinfo"] += 1
                    conn.sendall(netft_cal.pack_calinfo_response(self.cal))

    # ------------------------------------------------ HTTP (routed by emulator_http.make_handler)
    def netftapi2(self) -> str:
        with self._lock:
            status = (self._fault_status | rdt.STATUS_SUMMARY) if self._fault_status else 0
        cfg = netft_cal.NetFTConfig(self.s.product_name, self.cal, self.s.rate_hz, self.s.buffer_records,
                              status, self.s.serial)
        return netft_cal.build_netftapi2(cfg)

    def apply_fault(self, q: dict[str, str]) -> dict[str, object]:
        with self._lock:
            if q.get("clear") in ("1", "true"):   # faults and the software bias
                self._fault_status, self._drop, self._freeze, self._mute = 0, 0.0, False, False
                self._stuck = False
                self._bias = (0,) * 6
            if "status" in q:
                self._fault_status = int(q["status"], 0) % rdt.U32
            if "drop" in q:
                self._drop = min(1.0, max(0.0, float(q["drop"])))
            if "freeze" in q:
                self._freeze = q["freeze"] in ("1", "true")
            if "mute" in q:
                self._mute = q["mute"] in ("1", "true")
            if "stuck" in q:
                self._stuck = q["stuck"] in ("1", "true")
            return {"status": self._fault_status, "drop": self._drop, "freeze": self._freeze,
                    "stuck": self._stuck, "mute": self._mute}

    def apply_wrench(self, q: dict[str, str]) -> list[float]:
        with self._lock:
            for i, k in enumerate(("tx", "ty", "tz", "fx", "fy", "fz")):
                if k in q:
                    self._wrench[i] = float(q[k])
            return [float(v) for v in self._wrench]

    def snapshot(self) -> dict[str, object]:
        with self._lock:
            return {**self.stats, "client": list(self._client) if self._client else None,
                    "streaming": self._streaming, "rdt_sequence": self._rdt_seq,
                    "bias_counts": [int(v) for v in self._bias], **self.ports}


# ---------------------------------------------------------------------------------------- CLI


class ForceEmulatorService(Service[NetFTEmulatorSettings]):
    """The emulator on the bus: serves the simulated wrench in ``ft`` (hardware-in-the-loop)."""

    name = "force_emulator"
    settings_type = NetFTEmulatorSettings

    def setup(self) -> None:
        self.latest = np.zeros(6)
        self.emu = NetFTEmulator(self.settings).start()
        self.emu.set_source(lambda _t: self.latest)
        s = self.settings
        if s.bus_input == "tool":
            self.tool = ftcal.FtCalibration(bias=np.asarray(s.tool_bias), mass_kg=s.tool_mass_kg,
                                            com_m=np.asarray(s.tool_com_m))
            self.R_tip_ft = s.T_tip_ft.matrix()[:3, :3]
            self.latest = self.tool.bias + ftcal.gravity_wrench(self.tool, np.eye(3))
            self.subscribe(s.bus_topic or "mocap/pose", FrameTransforms, self.on_pose, queue=1)
        elif s.bus_input == "truth":
            self.subscribe(s.bus_topic or "sim/truth", sim_pb2.SimTruth, self.on_truth, queue=1,
                           stale_after_s=0.5)
        else:
            self.subscribe(s.bus_topic or "sim/force/wrench", force_pb2.WrenchStamped,
                           self.on_wrench, queue=1, stale_after_s=0.5)
        print(json.dumps({"emulator": "force", **self.emu.ports}), flush=True)
        self.log.info("force emulator (bus mode): %s", self.emu.ports)

    def _take(self, w: common_pb2.Wrench) -> None:
        self.latest = codec.decode_wrench(w).as_vector()

    def on_pose(self, m: FrameTransforms) -> None:
        for tf in m.transforms:
            if tf.child_frame_id == self.settings.tool_frame:
                R = codec.decode_rotation(tf.rotation) @ self.R_tip_ft
                self.latest = self.tool.bias + ftcal.gravity_wrench(self.tool, R)
                return

    def on_truth(self, m: sim_pb2.SimTruth) -> None:
        self._take(m.wrench_ft)

    def on_wrench(self, m: force_pb2.WrenchStamped) -> None:
        if m.header.frame_id not in ("", "ft"):   # the device measures in ft, nothing else
            self.health.count("wrong_frame")
            return
        self._take(m.wrench)

    def teardown(self) -> None:
        self.emu.close()


def _standalone(s: NetFTEmulatorSettings) -> int:
    emu = NetFTEmulator(s).start()
    print(json.dumps({"emulator": "force", **emu.ports}), flush=True)
    log.info("Net F/T emulator on %s: %s", s.host, emu.ports)
    return until_stopped(emu.close)


def main(argv: list[str] | None = None) -> int:
    """``tdacm run force.emulator [--config F] [--set k=v]``; ``source=bus`` joins the bus."""
    return emulator_main("force.emulator", ForceEmulatorService, argv, _standalone)


if __name__ == "__main__":
    sys.exit(main())
