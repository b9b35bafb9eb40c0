"""``tdacm operator <action>`` and ``tdacm estop``: the operator's commands on the bus.

``tdacm operator reset`` clears a latched safety decision (the supervisor refuses, and says why
on ``safety/state``, while a cause persists; ``--ack-gone NAME`` first acknowledges that a
service which left a fault was removed for good, docs/safety.md); ``start`` / ``stop`` move the
controller out of or into idle; ``arm``, ``disarm``, ``offboard`` and ``land`` go to the vehicle service.
``tdacm estop`` engages the e-stop, ``tdacm estop --release`` releases it (then reset).
The command is repeated ``--repeat`` times (the bus gives no delivery receipt), and the
``safety/state`` that follows is printed; with none within ``--wait`` s the exit status is 1.
"""

from __future__ import annotations

import argparse
import contextlib
import getpass
import sys
import threading
import time
from typing import Any

from schemas import safety_pb2
from services.cli.bustools import add_bus_args, open_bus
from services.runtime.bus import Publisher, decode, key

Op = safety_pb2.OperatorCommand
ACTIONS = {"reset": Op.RESET_SAFETY, "start": Op.START, "stop": Op.STOP, "arm": Op.ARM,
           "disarm": Op.DISARM, "offboard": Op.OFFBOARD, "land": Op.LAND}
LEVELS = {v: k for k, v in safety_pb2.SafetyState.Level.items()}
EXIT_OK = 0
EXIT_UNCONFIRMED = 1
"""Exit status when the command went out but no ``safety/state`` came back to confirm it."""


def _send(args: argparse.Namespace, topic: str, msg: Any) -> int:
    session = open_bus(args, "tdacm operator")
    state: list[safety_pb2.SafetyState] = []
    got = threading.Event()

    def on_state(sample: Any) -> None:
        with contextlib.suppress(Exception):
            state.append(decode(safety_pb2.SafetyState, sample.payload.to_bytes(),
                                str(sample.encoding)))
            got.set()

    sub = session.declare_subscriber(key(args.robot, "safety/state"), on_state)
    pub = Publisher(session, args.robot, topic, type(msg))
    time.sleep(0.2)  # let the declarations reach the router (the first put can be lost)
    for _ in range(args.repeat):
        msg.header.stamp_ns = time.time_ns()
        pub.put(msg)
        time.sleep(0.05)
    got.clear()
    got.wait(args.wait)
    sub.undeclare()
    session.close()
    if state:
        s = state[-1]
        print(f"safety/state: {LEVELS.get(s.level, s.level)}{' (latched)' if s.latched else ''}"
              + (f": {'; '.join(s.reasons)}" if s.reasons else ""))
        return EXIT_OK
    # sent, but nothing confirms that anyone acted on it: a script must not read that as done
    print("no safety/state seen (is the supervisor running?)")
    print(f"tdacm: {topic} sent {args.repeat} times, but no safety/state came back within "
          f"{args.wait:g} s", file=sys.stderr)
    return EXIT_UNCONFIRMED


def _common(parser: argparse.ArgumentParser) -> None:
    add_bus_args(parser, "operator")  # --tls CERT_DIR: the operator's identity, mutual TLS
    parser.add_argument("--repeat", type=int, default=3, help="times to send the command")
    parser.add_argument("--wait", type=float, default=1.5, help="seconds to wait for safety/state")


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
    return _send(args, "operator/cmd", msg)


def estop(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm estop", description="Engage or release the e-stop.")
    parser.add_argument("--release", action="store_true")
    parser.add_argument("--reason", default="operator")
    _common(parser)
    args = parser.parse_args(argv)
    msg = safety_pb2.EStop(engaged=not args.release, source=f"cli:{getpass.getuser()}",
                           reason=args.reason)
    return _send(args, "safety/estop", msg)


if __name__ == "__main__":
    sys.exit(main())
