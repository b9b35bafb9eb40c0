"""``tdacm topics``, ``tdacm echo`` and ``tdacm health``: look at a live bus from a terminal.

They join as a Zenoh client of the stack's router (``--connect``, default tcp/127.0.0.1:7447)
and decode with the type named in each sample's encoding, so they need no topic table.
On a secured deploy, ``--tls CERT_DIR`` presents the certificate of ``--identity`` from that
directory (``tdacm certs generate``; default identity ``observer``, which may read everything
and publish nothing) over mutual TLS, and the default endpoint becomes tls/127.0.0.1:7447.
``--set zenoh.KEY=VALUE`` takes any bus setting of the services (``zenoh.tls.cert=...``).

Exit status: 0 when the tool saw what it was asked for; 1 when it did not (no topic, no
service, fewer messages than ``--count``, or none at all), so that a script can tell "the stack
is not there" from "the stack is there"; 2 a usage error or a refused bus.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from google.protobuf import json_format

from schemas.registry import type_by_name
from services.runtime.bus import decode, open_session, type_name_of
from services.runtime.settings import ServiceSettings, ZenohSettings, load_settings
from tdacm.errors import ConfigError

DEFAULT_PORT = 7447


def add_bus_args(parser: argparse.ArgumentParser, identity: str) -> None:
    """``--connect``, ``--robot``, ``--tls CERT_DIR``, ``--identity`` and ``--set zenoh.K=V``."""
    parser.add_argument("--connect", default=None,
                        help=f"router endpoint (default tcp/127.0.0.1:{DEFAULT_PORT}, "
                             f"tls/127.0.0.1:{DEFAULT_PORT} with --tls)")
    parser.add_argument("--robot", default="acm1")
    parser.add_argument("--tls", type=Path, default=None, metavar="CERT_DIR",
                        help="mutual TLS with CERT_DIR/ca.pem and CERT_DIR/<identity>.pem/.key "
                             "(tdacm certs generate)")
    parser.add_argument("--identity", default=identity,
                        help=f"certificate identity with --tls (default {identity})")
    parser.add_argument("--set", dest="bus_sets", action="append", default=[],
                        metavar="zenoh.KEY=VALUE", help="a bus setting, as for the services")


def bus_settings(args: argparse.Namespace) -> ZenohSettings:
    """The client settings the bus arguments describe (ConfigError on a bad one)."""
    overrides = ["zenoh.mode=client", f"zenoh.identity={args.identity}"]
    if args.tls is not None:
        overrides.append(f"zenoh.tls_dir={args.tls}")
    scheme = "tls" if args.tls is not None else "tcp"
    overrides.append(f"zenoh.connect={[args.connect or f'{scheme}/127.0.0.1:{DEFAULT_PORT}']}")
    for item in args.bus_sets:
        if not item.startswith("zenoh."):
            raise ConfigError(f"--set {item!r}: only zenoh.* settings apply to a bus tool")
        overrides.append(item)
    return load_settings(ServiceSettings, overrides=overrides, environ={}).zenoh


def open_bus(args: argparse.Namespace, prog: str) -> Any:
    """A session from the bus arguments; exits 2 saying why on a bad setting or a refusal."""
    try:
        return open_session(bus_settings(args))
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except Exception as exc:  # zenoh.ZError: refused (no or wrong certificate, nothing there)
        print(f"{prog}: cannot join the bus: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def _common(parser: argparse.ArgumentParser) -> None:
    add_bus_args(parser, "observer")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def _session(args: argparse.Namespace) -> Any:
    return open_bus(args, "tdacm")


def _relative(key: str, robot: str) -> str:
    prefix = f"tdacm/{robot}/"
    return key[len(prefix):] if key.startswith(prefix) else key


def topics(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm topics", description="List live topics and rates.")
    _common(parser)
    parser.add_argument("--duration", type=float, default=2.0, help="seconds to listen")
    args = parser.parse_args(argv)
    stats: dict[str, dict[str, Any]] = defaultdict(lambda: {"count": 0, "bytes": 0, "type": ""})
    lock = threading.Lock()

    def on_sample(sample: Any) -> None:
        k = _relative(str(sample.key_expr), args.robot)
        with lock:
            s = stats[k]
            s["count"] += 1
            s["bytes"] += len(sample.payload)
            s["type"] = type_name_of(str(sample.encoding)) or str(sample.encoding)

    session = _session(args)
    sub = session.declare_subscriber(f"tdacm/{args.robot}/**", on_sample)
    time.sleep(args.duration)
    sub.undeclare()
    session.close()
    rows = [{"topic": k, "type": v["type"], "count": v["count"],
             "rate_hz": round(v["count"] / args.duration, 2),
             "bytes_per_msg": round(v["bytes"] / max(1, v["count"]))} for k, v in sorted(stats.items())]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0 if rows else 1
    if not rows:
        print(f"no topics under tdacm/{args.robot}/ in {args.duration:.1f} s (is the stack up?)")
        return 1
    w = max(len(r["topic"]) for r in rows)
    print(f"{'topic':<{w}}  {'rate Hz':>9}  {'bytes':>8}  type")
    for r in rows:
        print(f"{r['topic']:<{w}}  {r['rate_hz']:>9.1f}  {r['bytes_per_msg']:>8}  {r['type']}")
    return 0


def echo(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm echo", description="Print decoded messages.")
    parser.add_argument("topic", help="relative topic, e.g. force/wrench (wildcards allowed)")
    _common(parser)
    parser.add_argument("--count", type=int, default=0, help="stop after N messages (0: forever)")
    parser.add_argument("--timeout", type=float, default=0.0, help="give up after S seconds")
    args = parser.parse_args(argv)
    done = threading.Event()
    lock = threading.Lock()
    printed = 0

    def on_sample(sample: Any) -> None:
        nonlocal printed
        enc = str(sample.encoding)
        name = type_name_of(enc)
        cls = type_by_name(name) if name else None
        topic = _relative(str(sample.key_expr), args.robot)
        with lock:
            if done.is_set():
                return
            if cls is None:
                out: Any = {"topic": topic, "encoding": enc, "bytes": len(sample.payload)}
            else:
                try:
                    msg = decode(cls, sample.payload.to_bytes(), enc)
                    body = json_format.MessageToDict(msg, preserving_proto_field_name=True)
                    if name == "foxglove.CompressedImage":
                        body["data"] = f"<{len(msg.data)} bytes>"
                    out = {"topic": topic, "type": name, "message": body}
                except Exception as exc:  # show it, keep listening
                    out = {"topic": topic, "type": name, "error": str(exc)}
            print(json.dumps(out) if args.json else json.dumps(out, indent=2), flush=True)
            printed += 1
            if args.count and printed >= args.count:
                done.set()

    session = _session(args)
    sub = session.declare_subscriber(f"tdacm/{args.robot}/{args.topic}", on_sample)
    with contextlib.suppress(KeyboardInterrupt):
        done.wait(args.timeout if args.timeout > 0 else None)
    sub.undeclare()
    session.close()
    if (args.count and printed < args.count) or not printed:
        print(f"tdacm echo: got {printed} of {args.count or 'any'} messages", file=sys.stderr)
        return 1
    return 0


def health(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm health",
                                     description="Liveliness and health of the services.")
    _common(parser)
    parser.add_argument("--duration", type=float, default=1.5, help="seconds to listen")
    args = parser.parse_args(argv)
    from schemas import runtime_pb2

    session = _session(args)
    alive = sorted(_relative(str(r.ok.key_expr), args.robot).removeprefix("@live/")
                   for r in session.liveliness().get(f"tdacm/{args.robot}/@live/**") if r.ok)
    latest: dict[str, runtime_pb2.Health] = {}

    def on_health(sample: Any) -> None:
        try:
            msg = decode(runtime_pb2.Health, sample.payload.to_bytes(), str(sample.encoding))
        except Exception:
            return
        latest[msg.service] = msg

    sub = session.declare_subscriber(f"tdacm/{args.robot}/health/*", on_health)
    time.sleep(args.duration)
    sub.undeclare()
    session.close()
    report = []
    for name in sorted(set(alive) | set(latest)):
        h = latest.get(name)
        entry: dict[str, Any] = {"service": name, "alive": name in alive}
        if h is not None:
            entry.update({
                "state": h.state, "uptime_s": round(h.uptime_s, 1),
                "faults": [f"{f.name}: {f.detail}" for f in h.faults if f.active],
                "stale_inputs": [t.topic for t in h.topics if not t.output and t.stale],
                "problems": {t.topic: {k: getattr(t, k) for k in
                             ("drops", "decode_errors", "wrong_type", "seq_gaps", "invalid")
                             if getattr(t, k)} for t in h.topics
                             if t.drops or t.decode_errors or t.wrong_type or t.seq_gaps or t.invalid},
                "counters": dict(h.counters),
            })
        report.append(entry)
    if args.json:
        print(json.dumps(report, indent=2))
    elif not report:
        print(f"no services alive under tdacm/{args.robot}/")
    else:
        for e in report:
            state = e.get("state", "no health yet")
            print(f"{e['service']:<16} {'alive' if e['alive'] else 'GONE ':<6} {state}")
            for f in e.get("faults", []):
                print(f"    fault: {f}")
            for t in e.get("stale_inputs", []):
                print(f"    stale input: {t}")
            for t, p in e.get("problems", {}).items():
                print(f"    {t}: {p}")
    return 0 if report else 1
