"""Resim targets of the project's services (see `services.recorder.resim.ResimTarget`).

``controller``: the CONTROL engineer's pure message-level core, ``tdacm.control.ControllerCore``
(inputs vision/lines, force/wrench, controller/reference, vehicle/state, arm/state; outputs
vehicle/cmd, arm/cmd, controller/status). It is loaded when asked for, so that resim of other
targets works on an install where it is missing.
"""

from __future__ import annotations

import importlib
import json
from typing import Any

from google.protobuf.message import Message

from tdacm.errors import ConfigError

CONTROLLER_INPUTS = ("vision/lines", "force/wrench", "controller/reference", "vehicle/state",
                     "arm/state")
CONTROLLER_OUTPUTS = ("vehicle/cmd", "arm/cmd", "controller/status")


class ControllerTarget:
    """Drives ``tdacm.control.ControllerCore`` from logged inputs.

    The core is built from the controller settings found in the log (metadata
    ``tdacm.service.controller`` written by the controller service, when present), else from its
    defaults.
    """

    name = "controller"
    input_topics = CONTROLLER_INPUTS
    output_topics = CONTROLLER_OUTPUTS

    def __init__(self) -> None:
        control = importlib.import_module("tdacm.control")
        core_cls = getattr(control, "ControllerCore", None)
        if core_cls is None:
            raise ConfigError("resim controller: tdacm.control has no ControllerCore (the "
                              "controller's pure message-level core) in this checkout")
        self._core_cls = core_cls
        self._core: Any = None

    def reset(self, metadata: dict[str, dict[str, str]]) -> None:
        cfg = metadata.get("tdacm.service.controller", {}).get("settings")
        if cfg is not None and hasattr(self._core_cls, "from_settings"):
            self._core = self._core_cls.from_settings(json.loads(cfg))
        else:
            self._core = self._core_cls()

    def feed(self, topic: str, msg: Message) -> list[tuple[str, Message]]:
        out = self._core.feed(topic, msg)
        return list(out or [])


def controller() -> ControllerTarget:
    return ControllerTarget()
