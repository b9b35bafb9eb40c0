"""The Zenoh router of a stack: a Python session in router mode (there is no zenohd on PyPI).

``tdacm run router --set zenoh.listen='["tcp/127.0.0.1:7447"]'``. It publishes health like any
service, so ``tdacm health`` shows it; it declares no topics of its own.
"""

from __future__ import annotations

from pydantic import Field

from services.runtime.service import Service, run_service
from services.runtime.settings import ServiceSettings, ZenohSettings


def _router_zenoh() -> ZenohSettings:
    return ZenohSettings(mode="router", connect=[], listen=["tcp/127.0.0.1:7447"])


class RouterSettings(ServiceSettings):
    zenoh: ZenohSettings = Field(default_factory=_router_zenoh)


class RouterService(Service[RouterSettings]):
    name = "router"
    settings_type = RouterSettings

    def setup(self) -> None:
        if self.settings.zenoh.mode != "router":
            self.log.warning("router started in mode %s", self.settings.zenoh.mode)
        self.log.info("listening on %s", ", ".join(self.settings.zenoh.listen))


def main(argv: list[str] | None = None) -> int:
    return run_service(RouterService, argv)
