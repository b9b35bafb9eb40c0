"""A real publisher for launcher tests: force/wrench-typed ticks on test/in at 50 Hz, and a
controller/status saying 'contact' when TICKER_MODE=contact."""

from __future__ import annotations

import os
import sys

from schemas import controller_pb2, force_pb2
from services.runtime import Service, ServiceSettings, run_service


class TickerService(Service[ServiceSettings]):
    name = "ticker"
    settings_type = ServiceSettings

    def setup(self) -> None:
        self.pub = self.publisher("test/in", force_pb2.WrenchStamped)
        self.status = self.publisher("controller/status", controller_pb2.ControllerStatus)
        self.every(0.02, self.tick)

    def tick(self, now_ns: int) -> None:
        m = force_pb2.WrenchStamped()
        m.header.stamp_ns = now_ns
        m.wrench.linear.z = 1.0
        self.pub.put(m)
        s = controller_pb2.ControllerStatus(mode=os.environ.get("TICKER_MODE", "free_flight"))
        s.header.stamp_ns = now_ns
        self.status.put(s)


if __name__ == "__main__":
    sys.exit(run_service(TickerService, sys.argv[1:]))
