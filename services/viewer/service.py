"""The live viewer: bus -> Rerun, off the control path (``tdacm run viewer``).

Modes (``--set mode=...``):

- ``save``: stream to an ``.rrd`` file (`out`); open it later with ``rerun FILE.rrd``.
- ``serve``: start Rerun's gRPC proxy (the ``rerun`` CLI of the wheel) bound to `bind`
  (loopback by default; the Python ``serve_grpc`` has no bind option and listens on all
  interfaces) with ``--server-memory-limit``, and stream to it; watch with
  ``rerun --connect rerun+http://127.0.0.1:<port>/proxy`` (over an SSH tunnel from elsewhere).
- ``connect``: stream to a viewer or proxy that already runs at `url`.

Every mode sends the layout of `services.viewer.blueprint` as the recording's default
blueprint (3D, the image with its lines, force against set-point, ||e_s||, health).

The service is a separate process that only subscribes: bounded receive rings (the newest
samples win), decimation per entity and columnar batches (`services.viewer.bridge`) keep its
CPU and memory bounded, and nothing it does can block a publisher.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path
from typing import Any, Literal

import rerun as rr
from pydantic import Field

from services.runtime import Service, ServiceSettings, run_service
from services.runtime.children import die_with_parent
from services.runtime.observe import StampDecimator, subscribe_observer
from services.viewer.blueprint import blueprint
from services.viewer.bridge import RerunBridge
from services.viewer.convert import APP_ID, rerun_cli

HIGH_RATE_QUEUE = 4000  # samples kept per 1 kHz input between loop passes
LOW_RATE_QUEUE = 4
FAST_TOPICS = ("force/wrench", "arm/cmd", "vehicle/cmd", "controller/status", "sim/truth")


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ViewerSettings(ServiceSettings):
    mode: Literal["save", "serve", "connect"] = "save"
    out: Path = Field(Path("runs/live.rrd"), description="save: the .rrd file")
    url: str = Field("rerun+http://127.0.0.1:9876/proxy", description="connect: viewer url")
    bind: str = Field("127.0.0.1", description="serve: address of the gRPC proxy")
    grpc_port: int = Field(0, ge=0, le=65535, description="serve: port (0 = a free one)")
    server_memory_limit: str = Field("512MB", description="serve: proxy buffer for late viewers")
    image_hz: float = Field(10.0, gt=0.0, le=60.0)
    pose_hz: float = Field(30.0, gt=0.0, le=1000.0)
    scalar_hz: float = Field(0.0, ge=0.0, description="live plots of the 1 kHz streams at most "
                             "this often (stamp time; 0: every sample, as offline conversion)")
    batch: int = Field(500, ge=1, description="scalar rows per send_columns")
    flush_period_s: float = Field(0.1, gt=0.0, description="send buffered scalars this often")


class ViewerService(Service[ViewerSettings]):
    name = "viewer"
    settings_type = ViewerSettings

    def setup(self) -> None:
        s = self.settings
        self.proxy: subprocess.Popen[bytes] | None = None
        self.rec = rr.RecordingStream(APP_ID, recording_id=f"{s.robot}-live-{time.time_ns()}")
        if s.mode == "save":
            s.out.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(s.out, default_blueprint=blueprint())
            self.log.info("saving to %s", s.out)
        elif s.mode == "serve":
            port = s.grpc_port or _free_port(s.bind)
            self.proxy = subprocess.Popen(
                [str(rerun_cli()), "--serve-grpc", "--bind", s.bind, "--port", str(port),
                 "--server-memory-limit", s.server_memory_limit],
                env={**os.environ, "RERUN_ANALYTICS": "0"}, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
            self._wait_port(s.bind, port)
            self.url = f"rerun+http://{s.bind}:{port}/proxy"
            self.rec.connect_grpc(self.url, default_blueprint=blueprint())
            self.log.info("serving on %s (rerun --connect %s)", self.url, self.url)
        else:
            self.rec.connect_grpc(s.url, default_blueprint=blueprint())
            self.log.info("streaming to %s", s.url)
        self.bridge = RerunBridge(self.rec, image_hz=s.image_hz, pose_hz=s.pose_hz,
                                  batch=s.batch)
        period = int(1e9 / s.scalar_hz) if s.scalar_hz else 0
        self.decimator = StampDecimator({t: period for t in FAST_TOPICS})
        subscribe_observer(self, self.bridge.topics(), self._handler, fast=FAST_TOPICS,
                           fast_queue=HIGH_RATE_QUEUE, slow_queue=LOW_RATE_QUEUE)
        self.every(s.flush_period_s, self._flush)

    def _wait_port(self, host: str, port: int, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proxy is not None and self.proxy.poll() is not None:
                raise RuntimeError(f"rerun --serve-grpc exited with {self.proxy.returncode}")
            with socket.socket() as sock:
                if sock.connect_ex((host, port)) == 0:
                    return
            time.sleep(0.05)
        raise TimeoutError(f"rerun proxy did not listen on {host}:{port} in {timeout_s} s")

    def _handler(self, topic: str) -> Any:
        def on(msg: Any) -> None:
            if self.decimator.skip(topic, msg):
                self.health.count("scalars_decimated")
                return
            self.bridge.handle(topic, msg)
        return on

    def _flush(self, now_ns: int) -> None:
        self.bridge.flush()
        st = self.bridge.stats
        for name in ("logged", "decimated", "scalar_rows"):
            delta = getattr(st, name) - self.health.counter(name)
            if delta:
                self.health.count(name, delta)

    def teardown(self) -> None:
        self.bridge.flush()
        self.rec.flush()
        self.rec.disconnect()
        if self.proxy is not None:
            self.proxy.terminate()
            try:
                self.proxy.wait(5)
            except subprocess.TimeoutExpired:
                self.proxy.kill()


def main(argv: list[str] | None = None) -> int:
    return run_service(ViewerService, argv)
