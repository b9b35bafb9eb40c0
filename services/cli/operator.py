"""``tdacm operator <action>`` and ``tdacm estop``: the operator's commands on the bus.

``tdacm operator reset`` clears a latched safety decision (the supervisor refuses, and says why
on ``safety/state``, while a cause persists; ``--ack-gone NAME`` first acknowledges that a
service which left a fault was removed for good, docs/safety.md); ``start`` / ``stop`` move the
controller out of or into idle; ``arm``, ``disarm``, ``offboard`` and ``land`` go to the vehicle service.
``tdacm estop`` engages the e-stop, ``tdacm estop --release`` releases it (then reset).
The command is repeated ``--repeat`` times (the bus gives no delivery receipt). Then, for
``--wait`` s, the tool watches the topic that shows whether the command took (``CONFIRM``), and
judges the last message seen there: ``safety/state`` for reset and the e-stop,
``controller/status`` for start and stop, ``vehicle/state`` for the vehicle's actions. The
last ``safety/state`` is printed. Exit status: 0 the command took; 1 nothing came back on that
topic (nobody confirmed it); 3 it came back and says the command did not take (a refused
reset, a vehicle that did not arm); 2 a usage error or no bus.
"""

from __future__ import annotations

import argparse
import contextlib
import getpass
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from google.protobuf.message import Message

from schemas import controller_pb2, safety_pb2, vehicle_pb2
from services.cli.bustools import add_bus_args, open_bus
from services.runtime.bus import Publisher, decode, key

Op = safety_pb2.OperatorCommand
ACTIONS = {"reset": Op.RESET_SAFETY, "start": Op.START, "stop": Op.STOP, "arm": Op.ARM,
           "disarm": Op.DISARM, "offboard": Op.OFFBOARD, "land": Op.LAND}
LEVELS = {v: k for k, v in safety_pb2.SafetyState.Level.items()}
EXIT_OK = 0
EXIT_UNCONFIRMED = 1
"""Exit status when the command went out but nothing came back on the confirming topic."""
EXIT_REFUSED = 3
"""Exit status when the confirming topic says the command did not take."""


@dataclass(frozen=True)
class Confirm:
    """Where a command shows that it took: ``topic`` carries ``msg_type``; ``took`` judges the
    last message seen there after the command; ``what`` names the expected outcome."""

    topic: str
    msg_type: type[Message]
    took: Callable[[Any], bool]
    what: str


def _reset_took(s: safety_pb2.SafetyState) -> bool:
    return not s.latched and not any(r.startswith("reset refused") for r in s.reasons)


CONFIRM = {
    "reset": Confirm("safety/state", safety_pb2.SafetyState, _reset_took, "no longer latched"),
    "estop": Confirm("safety/state", safety_pb2.SafetyState,
                     lambda s: s.latched and any("e-stop" in r for r in s.reasons),
                     "latched on the e-stop"),
    "release": Confirm("safety/state", safety_pb2.SafetyState, lambda s: True,
                       "a safety/state (the decision stays latched until reset)"),
    "start": Confirm("controller/status", controller_pb2.ControllerStatus,
                     lambda m: m.mode != "idle", "the controller out of idle"),
    "stop": Confirm("controller/status", controller_pb2.ControllerStatus,
                    lambda m: m.mode == "idle", "the controller idle"),
    "arm": Confirm("vehicle/state", vehicle_pb2.VehicleState, lambda m: m.armed, "armed"),
    "disarm": Confirm("vehicle/state", vehicle_pb2.VehicleState, lambda m: not m.armed,
                      "disarmed"),
    "offboard": Confirm("vehicle/state", vehicle_pb2.VehicleState, lambda m: m.offboard,
                        "offboard"),
    "land": Confirm("vehicle/state", vehicle_pb2.VehicleState,
                    lambda m: "LAND" in m.mode.upper(), "a landing mode"),
}


def _watch(session: Any, robot: str, topic: str, msg_type: type[Message],
           into: list[Any]) -> Any:
    def on_sample(sample: Any) -> None:
        with contextlib.suppress(Exception):  # a message that does not decode confirms nothing
            into.append(decode(msg_type, sample.payload.to_bytes(), str(sample.encoding)))

    return session.declare_subscriber(key(robot, topic), on_sample)


def _describe(s: safety_pb2.SafetyState) -> str:
    return (f"safety/state: {LEVELS.get(s.level, s.level)}{' (latched)' if s.latched else ''}"
            + (f": {'; '.join(s.reasons)}" if s.reasons else ""))


def _send(args: argparse.Namespace, topic: str, msg: Any, confirm: Confirm) -> int:
    session = open_bus(args, "tdacm operator")
    states: list[safety_pb2.SafetyState] = []
    seen: list[Any] = states if confirm.topic == "safety/state" else []
    subs = [_watch(session, args.robot, "safety/state", safety_pb2.SafetyState, states)]
    if seen is not states:
        subs.append(_watch(session, args.robot, confirm.topic, confirm.msg_type, seen))
    pub = Publisher(session, args.robot, topic, type(msg))
    time.sleep(0.2)  # let the declarations reach the router (the first put can be lost)
    for _ in range(args.repeat):
        msg.header.stamp_ns = time.time_ns()
        pub.put(msg)
        time.sleep(0.05)
    del states[:], seen[:]  # what came before the command says nothing about it
    threading.Event().wait(args.wait)
    for sub in subs:
        sub.undeclare()
    session.close()
    print(_describe(states[-1]) if states else "no safety/state seen (is the supervisor running?)")
    if not seen:
        # sent, but nothing confirms that anyone acted on it: a script must not read that as done
        print(f"tdacm: {topic} sent {args.repeat} times, but no {confirm.topic} came back within "
              f"{args.wait:g} s", file=sys.stderr)
        return EXIT_UNCONFIRMED
    if not confirm.took(seen[-1]):
        print(f"tdacm: {topic} sent, but {confirm.topic} does not show it taken (expected "
              f"{confirm.what})", file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK


def _common(parser: argparse.ArgumentParser) -> None:
    add_bus_args(parser, "operator")  # --tls CERT_DIR: the operator's identity, mutual TLS
    parser.add_argument("--repeat", type=int, default=3, help="times to send the command")
    parser.add_argument("--wait", type=float, default=1.5,
                        help="seconds to watch for the confirmation")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm operator", description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=sorted(ACTIONS))
    parser.add_argument("--ack-gone", action="append", default=[], metavar="SERVICE",
                        help="reset only: acknowledge that SERVICE was removed for good, so "
                             "the supervisor forgets the faults it left (refused for a "
                             "required or a live service; repeatable)")
    _common(parser)
    args = parser.parse_args(argv)
    if args.ack_gone and args.action != "reset":
        parser.error("--ack-gone goes with reset only")
    msg = Op(action=ACTIONS[args.action], source=f"cli:{getpass.getuser()}",
             acknowledge_gone=args.ack_gone)
    return _send(args, "operator/cmd", msg, CONFIRM[args.action])


def estop(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm estop", description="Engage or release the e-stop.")
    parser.add_argument("--release", action="store_true")
    parser.add_argument("--reason", default="operator")
    _common(parser)
    args = parser.parse_args(argv)
    msg = safety_pb2.EStop(engaged=not args.release, source=f"cli:{getpass.getuser()}",
                           reason=args.reason)
    return _send(args, "safety/estop", msg, CONFIRM["release" if args.release else "estop"])


if __name__ == "__main__":
    sys.exit(main())
