"""A PX4-like or ArduPilot-like autopilot over MAVLink/UDP on loopback
(``tdacm run vehicle.emulator --set flavor=px4|ardupilot``).

Connect with pymavlink (``udpout:127.0.0.1:<port>``) or MAVSDK (``udpout://127.0.0.1:<port>``):
the autopilot answers every address it hears from (and ``remote``, if set). The first stdout
line is JSON: ``{"emulator": "vehicle", "flavor": ..., "host": ..., "port": ...}``; port 0
picks a free port. At exit (SIGTERM/SIGINT) a last JSON line ``{"emulator": "vehicle",
"counters": {...}}`` gives what it received and refused. The rules it follows are in
:mod:`services.vehicle.autopilot`.

``source: bus`` (hardware in the loop): the velocity the autopilot follows (its setpoint in
OFFBOARD/GUIDED, else zero with ``hold``) is published on ``hil_topic`` as
``tdacm.v1.VehicleCommand`` in ``world`` for the simulator, and the telemetry reports the
``uav`` state of ``sim/truth``. The autopilot stands for the real one here, so it converts
NED <-> world with the same functions as the vehicle service (``world_convention``).
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Literal

import numpy as np
from pydantic import Field

from schemas import codec, sim_pb2, vehicle_pb2
from services.runtime import EXIT_CONFIG, Service, ServiceSettings
from services.runtime.emulator import emulator_main, until_stopped
from services.vehicle.autopilot import AutopilotConfig, AutopilotEmulator
from tdacm.devices import mavlink_frames as mf
from tdacm.errors import ConfigError

log = logging.getLogger("vehicle.emulator")


class VehicleEmulatorSettings(ServiceSettings, AutopilotConfig):
    """The autopilot's settings plus the hardware-in-the-loop bridge."""

    source: Literal["internal", "bus"] = Field(
        "internal", description="internal: the autopilot's own vehicle; bus: sim/truth's")
    hil_topic: str = Field("hil/vehicle/cmd", description="bus: where the followed velocity goes")
    truth_topic: str = Field("sim/truth", description="bus: where the vehicle state comes from")
    hil_rate_hz: float = Field(50.0, gt=0, le=1000, description="bus: velocity rate")
    world_convention: Literal["flu", "enu"] = Field(
        "enu", description="world <-> NED: enu (REP-103, world x east) or flu (world x north, "
        "y west); tdacm.devices.mavlink_frames")


def _q_wxyz(q: np.ndarray) -> np.ndarray:
    """(x, y, z, w) as sent -> (w, x, y, z); an unset (zero) quaternion is the identity."""
    return q[[3, 0, 1, 2]] if q.any() else np.array([1.0, 0.0, 0.0, 0.0])


def _start(s: VehicleEmulatorSettings) -> AutopilotEmulator:
    """The autopilot on its UDP port, and the first stdout line."""
    ap = AutopilotEmulator(AutopilotConfig(**{k: getattr(s, k) for k in AutopilotConfig.model_fields}))
    ap.start()
    print(json.dumps({"emulator": "vehicle", "flavor": s.flavor, "host": ap.host,
                      "port": ap.port}), flush=True)
    return ap


def _last_line(ap: AutopilotEmulator) -> None:
    # the last line: what it received and refused (signing, disarm, offboard), for tests
    print(json.dumps({"emulator": "vehicle", "counters": ap.counters}), flush=True)


class VehicleEmulatorService(Service[VehicleEmulatorSettings]):
    """Hardware in the loop over the bus: publish the velocity the autopilot follows for the
    sim, report the vehicle state of sim/truth in the telemetry."""

    name = "vehicle_emulator"
    settings_type = VehicleEmulatorSettings

    def setup(self) -> None:
        s = self.settings
        self.ap = _start(s)
        self.hil = self.publisher(s.hil_topic, vehicle_pb2.VehicleCommand)
        self.subscribe(s.truth_topic, sim_pb2.SimTruth, self.on_truth, queue=1)
        self.every(1.0 / s.hil_rate_hz, self.publish_velocity)
        self.every(5.0, lambda _now: log.info("%s armed=%s %s", self.ap.mode_name(), self.ap.armed,
                                              self.ap.counters), "status_log")

    def on_truth(self, m: sim_pb2.SimTruth) -> None:
        conv = self.settings.world_convention
        p, q = codec.decode_pose(m.uav)
        R_w_uav = mf.quat_wxyz_to_R(_q_wxyz(q))
        tw = codec.decode_twist(m.uav_twist)  # body, uav (FLU)
        v_w = R_w_uav @ tw.linear
        self.ap.set_external_state(
            mf.world_to_ned(p, conv), mf.world_to_ned(v_w, conv),
            mf.R_ned_frd_from_world(R_w_uav, conv), mf.flu_to_frd(tw.angular))

    def publish_velocity(self, now_ns: int) -> None:
        v_ned, r_ned, following = self.ap.followed_velocity()
        v_w = mf.ned_to_world(v_ned, self.settings.world_convention)
        self.hil.put(codec.vehicle_command(now_ns, v_w, mf.yaw_rate_ned_to_world(r_ned),
                                           hold=not following))

    def teardown(self) -> None:
        if hasattr(self, "ap"):  # setup may have failed before the autopilot started
            self.ap.close()
            _last_line(self.ap)


def _standalone(s: VehicleEmulatorSettings) -> int:
    try:
        ap = _start(s)
    except ConfigError as e:  # e.g. an unreadable or open signing key file
        print(f"vehicle.emulator: {e}", file=sys.stderr)
        return EXIT_CONFIG

    def close() -> None:
        ap.close()
        _last_line(ap)

    return until_stopped(close, 5.0, lambda: log.info("%s armed=%s %s", ap.mode_name(),
                                                      ap.armed, ap.counters))


def main(argv: list[str] | None = None) -> int:
    """``tdacm run vehicle.emulator [--config F] [--set k=v]``; ``source=bus`` joins the bus."""
    return emulator_main("vehicle.emulator", VehicleEmulatorService, argv, _standalone)


if __name__ == "__main__":
    sys.exit(main())
