"""ODrive tendon motors behind a socketcand hub on loopback (``tdacm run tendons.emulator``).

Clients connect with python-can: ``can.Bus(interface="socketcand", host=..., port=...,
channel="can0")``. The first stdout line is JSON: ``{"emulator": "tendons", "host": ...,
"port": ..., "channel": ...}``; port 0 picks a free port. Settings (``--config``/``--set``):
``motors.*`` (node ids, cyclic rates, gains, tendon load, faults, see
:class:`services.tendons.motors.MotorBankConfig`), ``host``, ``port``, ``channel``.

``source: bus`` (hardware in the loop): the tendon displacements the motors are driven to are
published on ``hil_topic`` (``tdacm.v1.ArmCommand``, TENDON_DISPLACEMENT, m, pull > 0) for the
simulator, and the tendon tensions of ``sim/truth`` load the motors instead of the spring model,
corrected for how far each spool has turned since the sim's sample (``MotorBank.set_external_load``;
set ``motors.axis.tendon_stiffness`` to the sim's tendon, as ``deploy/hil.yaml`` does).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from services.runtime.settings import ZenohSettings, load_settings
from services.runtime.signals import StopSignal
from services.tendons.hub import SocketcandHub
from services.tendons.motors import MotorBank, MotorBankConfig
from tdacm.errors import ConfigError

log = logging.getLogger("tendons.emulator")


class TendonsEmulatorSettings(BaseModel):
    """Settings of the motor emulator; loopback by default."""

    model_config = ConfigDict(extra="forbid")
    host: str = "127.0.0.1"
    port: int = Field(0, ge=0, le=65535, description="socketcand TCP port (socketcand: 29536)")
    channel: str = "can0"
    bitrate_bps: float = Field(1e6, gt=0)
    motors: MotorBankConfig = Field(default_factory=MotorBankConfig)
    source: Literal["internal", "bus"] = "internal"
    robot: str = "acm1"
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    hil_topic: str = "hil/arm/cmd"
    truth_topic: str = "sim/truth"
    hil_rate_hz: float = Field(200.0, gt=0, le=1000)
    stats_period_s: float = Field(5.0, gt=0)


class _BusSource:
    """Hardware in the loop over Zenoh: publish displacements, take tensions from sim/truth."""

    def __init__(self, bank: MotorBank, s: TendonsEmulatorSettings) -> None:
        from schemas import arm_pb2, sim_pb2
        from services.runtime.bus import Publisher, decode, key, open_session

        self.bank, self.s = bank, s
        self.session = open_session(s.zenoh)
        self.pub = Publisher(self.session, s.robot, s.hil_topic, arm_pb2.ArmCommand)
        self._arm_pb2 = arm_pb2
        n = len(s.motors.node_ids)

        def on_truth(sample: Any) -> None:  # Zenoh thread: no Zenoh calls here
            try:
                m = decode(sim_pb2.SimTruth, sample.payload.to_bytes(), str(sample.encoding))
            except Exception:
                return
            if len(m.tendon_tension) == n:
                pulls = list(m.tendon_displacement) if len(m.tendon_displacement) == n else None
                bank.set_external_load(list(m.tendon_tension), pulls)

        self.sub = self.session.declare_subscriber(key(s.robot, s.truth_topic), on_truth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hil-pub", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.s.hil_rate_hz
        while not self._stop.wait(period):
            m = self._arm_pb2.ArmCommand(mode=self._arm_pb2.ArmCommand.TENDON_DISPLACEMENT)
            m.header.stamp_ns = time.time_ns()
            m.header.frame_id = "arm_base"
            m.values.extend(self.bank.tendon_displacements())
            self.pub.put(m)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sub.undeclare()
        self.session.close()


def parse(argv: list[str] | None) -> tuple[TendonsEmulatorSettings, str]:
    p = argparse.ArgumentParser(prog="tdacm run tendons.emulator", description=__doc__)
    p.add_argument("--config", type=Path, help="YAML settings file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--log-level", default="INFO")
    a = p.parse_args(argv)
    return load_settings(TendonsEmulatorSettings, a.config, a.overrides), a.log_level


def main(argv: list[str] | None = None) -> int:
    try:
        s, level = parse(argv)
    except ConfigError as e:
        print(f"tendons.emulator: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s [tendons.emulator] %(message)s")
    hub = SocketcandHub(s.host, s.port, s.channel, s.bitrate_bps).start()
    bank = MotorBank(hub, s.motors).start()
    hil = _BusSource(bank, s) if s.source == "bus" else None
    print(json.dumps({"emulator": "tendons", "host": hub.host, "port": hub.port,
                      "channel": s.channel}), flush=True)
    stop = StopSignal()  # the handler only notes it (services/runtime/signals.py)
    bits0, t0 = hub.bits, time.monotonic()
    try:
        while not stop.wait(s.stats_period_s):
            t = time.monotonic()
            load = (hub.bits - bits0) / (t - t0) / s.bitrate_bps
            log.info("bus load %.1f %% (%d frames, %d clients)", 100 * load, hub.frames,
                     hub.clients())
            bits0, t0 = hub.bits, t
    finally:
        if hil is not None:
            hil.close()
        bank.close()
        hub.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
