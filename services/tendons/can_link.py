"""The tendon drives' CAN link, as the tendons service (services/tendons/service.py) and
``tdacm calibrate tendons`` (services/cli/calibrate_tendons_links.py) both open and read it:
python-can on the settings' interface, CAN Simple frames decoded through the DBC and matched to
a motor by node id."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import can

from services.tendons.odrive_can import CanSimple

if TYPE_CHECKING:
    from services.tendons.service import TendonsSettings

RECV_TIMEOUT_S = 0.05  # a reader's wait per frame: how soon it sees its stop flag


def open_bus(s: TendonsSettings) -> can.BusABC:
    """python-can on ``s.can_interface``/``s.can_channel`` (socketcand: at its host and port)."""
    kw: dict[str, object] = {"interface": s.can_interface, "channel": s.can_channel}
    if s.can_interface == "socketcand":
        kw.update(host=s.socketcand_host, port=s.socketcand_port)
    # python-can's socketcand client warns on every TCP read that ends mid-frame, then
    # completes the frame from the next read: routine on a busy link, not worth a line
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    return can.Bus(**kw)


def recv_frame(bus: can.BusABC, cs: CanSimple, index: dict[int, int]
               ) -> tuple[int, str, dict[str, Any]] | None:
    """The next CAN Simple frame of one of our motors, as (motor index, message name, signals),
    waiting up to RECV_TIMEOUT_S; None when none came, or it was an extended or error frame, or
    a node not in ``index`` (node id -> motor index). Raises can.CanError from the link and
    DecodeError on a frame the DBC does not know."""
    msg = bus.recv(RECV_TIMEOUT_S)
    if msg is None or msg.is_extended_id or msg.is_error_frame:
        return None
    node, name, sig = cs.decode(msg.arbitration_id, bytes(msg.data))
    i = index.get(node)
    return None if i is None else (i, name, sig)
