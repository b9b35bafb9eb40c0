"""What every service shares: the Zenoh session, typed pub/sub, settings, clock, health, lifecycle.

Write a service like this (``services/<name>/service.py``)::

    from pydantic import Field
    from schemas import force_pb2
    from services.runtime import Service, ServiceSettings, run_service

    class ForceSettings(ServiceSettings):
        rdt_port: int = Field(49152, ge=0, le=65535)

    class ForceService(Service[ForceSettings]):
        name = "force"
        settings_type = ForceSettings

        def setup(self) -> None:
            self.pub = self.publisher("force/wrench", force_pb2.WrenchStamped)
            self.cmd = self.subscribe("arm/cmd", arm_pb2.ArmCommand, self.on_cmd,
                                      queue=1, stale_after_s=0.1)
            self.every(0.001, self.tick)       # tick(now_ns) on the service clock
            self.spawn(self.rx_loop)           # I/O thread; return when self.stopping is set

    def main(argv: list[str] | None = None) -> int:
        return run_service(ForceService, argv)

Rules the runtime enforces for you:

- Key expressions are ``tdacm/<robot>/<topic>``; each sample's encoding names its type
  (``application/protobuf;tdacm.v1.WrenchStamped``) and its attachment carries the publisher
  id and sequence number. ``Publisher.put`` fills ``header.seq``; you fill ``stamp_ns`` (when the
  data was sensed) and ``frame_id``.
- Inputs are decoded on the loop thread. Wrong type, malformed bytes and non-finite numbers are
  rejected, counted per topic and logged at most once per 5 s; they never reach the handler.
- ``queue=1`` keeps only the newest sample; ring overflow is counted as drops.
- Publishers drop rather than block under congestion: a slow reader (a starved recorder) loses
  samples, counted as gaps in its health, and never stalls the loop for everyone else; pass
  ``reliable_block=True`` where every sample must reach a recording (replay).
- ``health/<instance>`` carries per-topic counts, rates, drops, decode errors, gaps, age and
  staleness, plus ``self.health.count(...)`` counters and ``self.health.set_fault(...)`` faults.
- A handler exception is counted and raises the ``handler_error`` fault; the service goes on.
- Exit status: 0 clean stop, 1 failure, 2 configuration error.
"""

from services.runtime.bus import Publisher, RawSample, Subscription, TopicStats, decode, key
from services.runtime.clock import Clock, SimClock
from services.runtime.health import Health
from services.runtime.service import (
    EXIT_CONFIG,
    EXIT_FAILURE,
    EXIT_OK,
    IMAGE_CACHE,
    Service,
    run_service,
)
from services.runtime.settings import ServiceSettings, ZenohSettings, load_settings

__all__ = [
    "EXIT_CONFIG",
    "EXIT_FAILURE",
    "EXIT_OK",
    "IMAGE_CACHE",
    "Clock",
    "Health",
    "Publisher",
    "RawSample",
    "Service",
    "ServiceSettings",
    "SimClock",
    "Subscription",
    "TopicStats",
    "ZenohSettings",
    "decode",
    "key",
    "load_settings",
    "run_service",
]
