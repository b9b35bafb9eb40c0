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

import json
import logging
import sys
import time
from typing import Literal

from pydantic import Field

from schemas import arm_pb2, codec, sim_pb2
from services.runtime import Service, ServiceSettings
from services.runtime.emulator import emulator_main, until_stopped
from services.tendons.hub import SocketcandHub
from services.tendons.motors import MotorBank, MotorBankConfig

log = logging.getLogger("tendons.emulator")


class TendonsEmulatorSettings(ServiceSettings):
    """Settings of the motor emulator; loopback by default."""

    host: str = "127.0.0.1"
    port: int = Field(0, ge=0, le=65535, description="socketcand TCP port (socketcand: 29536)")
    channel: str = "can0"
    bitrate_bps: float = Field(1e6, gt=0, description="CAN bit rate, for the bus-load figure")
    motors: MotorBankConfig = Field(default_factory=MotorBankConfig)
    source: Literal["internal", "bus"] = Field(
        "internal", description="internal: the spring model loads the motors; bus: sim/truth does")
    hil_topic: str = Field("hil/arm/cmd", description="bus: where the displacements go (m)")
    truth_topic: str = Field("sim/truth", description="bus: where the tendon tensions come from")
    hil_rate_hz: float = Field(200.0, gt=0, le=1000, description="bus: displacement rate")
    stats_period_s: float = Field(5.0, gt=0, description="bus-load log period")


class _Motors:
    """The socketcand hub and the motor bank behind it, and the first stdout line."""

    def __init__(self, s: TendonsEmulatorSettings) -> None:
        self.hub = SocketcandHub(s.host, s.port, s.channel, s.bitrate_bps).start()
        self.bank = MotorBank(self.hub, s.motors).start()
        self.bitrate = s.bitrate_bps
        self._bits, self._t = self.hub.bits, time.monotonic()
        print(json.dumps({"emulator": "tendons", "host": self.hub.host, "port": self.hub.port,
                          "channel": s.channel}), flush=True)

    def log_load(self, logger: logging.Logger) -> None:
        t = time.monotonic()
        load = (self.hub.bits - self._bits) / max(t - self._t, 1e-9) / self.bitrate
        logger.info("bus load %.1f %% (%d frames, %d clients)", 100 * load, self.hub.frames,
                    self.hub.clients())
        self._bits, self._t = self.hub.bits, t

    def close(self) -> None:
        self.bank.close()
        self.hub.close()


class TendonsEmulatorService(Service[TendonsEmulatorSettings]):
    """Hardware in the loop over the bus: publish the displacements the motors are driven to,
    load the motors with the tensions of sim/truth."""

    name = "tendons_emulator"
    settings_type = TendonsEmulatorSettings

    def setup(self) -> None:
        s = self.settings
        self.motors = _Motors(s)
        self.n = len(s.motors.node_ids)
        self.hil = self.publisher(s.hil_topic, arm_pb2.ArmCommand)
        self.subscribe(s.truth_topic, sim_pb2.SimTruth, self.on_truth, queue=1)
        self.every(1.0 / s.hil_rate_hz, self.publish_displacements)
        self.every(s.stats_period_s, lambda _now: self.motors.log_load(self.log), "bus_load")

    def on_truth(self, m: sim_pb2.SimTruth) -> None:
        if len(m.tendon_tension) != self.n:
            self.health.count("truth_wrong_tendon_count")
            return
        pulls = (codec.decode_doubles(m, "tendon_displacement").tolist()
                 if len(m.tendon_displacement) == self.n else None)
        self.motors.bank.set_external_load(codec.decode_doubles(m, "tendon_tension").tolist(), pulls)

    def publish_displacements(self, now_ns: int) -> None:
        self.hil.put(codec.arm_command(now_ns, arm_pb2.ArmCommand.TENDON_DISPLACEMENT,
                                       self.motors.bank.tendon_displacements()))

    def teardown(self) -> None:
        if hasattr(self, "motors"):  # setup may have failed before the hub started
            self.motors.close()


def _standalone(s: TendonsEmulatorSettings) -> int:
    motors = _Motors(s)
    return until_stopped(motors.close, s.stats_period_s, lambda: motors.log_load(log))


def main(argv: list[str] | None = None) -> int:
    """``tdacm run tendons.emulator [--config F] [--set k=v]``; ``source=bus`` joins the bus."""
    return emulator_main("tendons.emulator", TendonsEmulatorService, argv, _standalone)


if __name__ == "__main__":
    sys.exit(main())
