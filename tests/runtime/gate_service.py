"""A real service used by the runtime tests: one SafetyGate and nothing else (no other input,
no timer but health), so only the gate's own deadline timer can notice a silence. Each time it
fires a hold it publishes ``test/out``: ``linear.x`` the age of the last ``safety/state`` then
(s, from its receipt), ``linear.y`` how many holds so far. Run as
``python tests/runtime/gate_service.py --set ...``."""

from __future__ import annotations

import sys
import time

from pydantic import Field

from schemas import force_pb2
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.safety_gate import SafetyGate


class GateSettings(ServiceSettings):
    safety_deadline_s: float = Field(0.3, gt=0.0)


class GateService(Service[GateSettings]):
    name = "gate"
    settings_type = GateSettings

    def setup(self) -> None:
        self.out = self.publisher("test/out", force_pb2.WrenchStamped)
        self.holds = 0
        # each fresh state is judged on arrival (as the vehicle's on_safety does); only the
        # gate's deadline timer can notice that they stopped
        self.gate = SafetyGate(self, self.settings.safety_deadline_s,
                               handler=lambda m: self.gate.decide(), on_stale=self.on_stale)

    def on_stale(self) -> None:
        self.holds += 1
        rx = self.gate.sub.stats.last_rx_mono
        m = force_pb2.WrenchStamped()
        m.header.stamp_ns = time.time_ns()
        m.wrench.linear.x = -1.0 if rx is None else time.monotonic() - rx
        m.wrench.linear.y = float(self.holds)
        self.out.put(m)


if __name__ == "__main__":
    sys.exit(run_service(GateService, sys.argv[1:]))
