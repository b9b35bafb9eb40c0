"""The HTTP port of the Net F/T emulator (:mod:`services.force.emulator`): the device's
``/netftapi2.xml`` and the test hooks under ``/tdacm/`` (``fault``, ``wrench``, ``stats``; the
emulator's module doc says what each does). Query values that do not parse answer 400.
"""

from __future__ import annotations

import json
import logging
from http.server import BaseHTTPRequestHandler
from typing import Protocol
from urllib.parse import parse_qs, urlparse

log = logging.getLogger("force.emulator")


class Endpoints(Protocol):
    """What the handler calls on the emulator (:class:`services.force.emulator.NetFTEmulator`)."""

    stats: dict[str, int]

    def netftapi2(self) -> str: ...

    def apply_fault(self, q: dict[str, str]) -> dict[str, object]: ...

    def apply_wrench(self, q: dict[str, str]) -> list[float]: ...

    def snapshot(self) -> dict[str, object]: ...


def make_handler(emu: Endpoints) -> type[BaseHTTPRequestHandler]:
    """The request handler of ``emu``'s HTTP port (routes in the module doc)."""

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, fmt: str, *args: object) -> None:
            log.debug("http: " + fmt, *args)

        def _reply(self, code: int, body: str, ctype: str) -> None:
            data = body.encode()
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self) -> None:
            emu.stats["http"] += 1
            url = urlparse(self.path)
            q = {k: v[-1] for k, v in parse_qs(url.query).items()}
            try:
                if url.path == "/netftapi2.xml":
                    self._reply(200, emu.netftapi2(), "application/xml")
                elif url.path == "/tdacm/fault":
                    self._reply(200, json.dumps(emu.apply_fault(q)), "application/json")
                elif url.path == "/tdacm/wrench":
                    self._reply(200, json.dumps(emu.apply_wrench(q)), "application/json")
                elif url.path == "/tdacm/stats":
                    self._reply(200, json.dumps(emu.snapshot()), "application/json")
                else:
                    self._reply(404, "not found\n", "text/plain")
            except ValueError as e:
                self._reply(400, f"bad request: {e}\n", "text/plain")

        do_POST = do_GET

    return Handler
