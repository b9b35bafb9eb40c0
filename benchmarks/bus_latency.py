"""Round-trip latency through the runtime vs raw Zenoh Python vs plain sockets, in one run.

    python benchmarks/bus_latency.py [--small N] [--frames N] [--puts N]

A ping goes from this process to an echo process and back, for a 64 B message and a 640x480 RGB
frame. Echo processes: a runtime ``Service`` (decode, dispatch on the loop thread, ``put``), a raw
Zenoh session receiving on a FIFO channel, a UDP socket (64 B) and a TCP socket (frame). The
runtime's and raw Zenoh's round trips alternate, so that both see the same load. Prints
JSON with p50/p99 in microseconds and the runtime/raw-Zenoh ratios (goals, issue 18: <= 1.2 on
64 B, <= 1.3 on the frame). The runtime's publishers keep a recovery cache
(``zenoh.recovery_cache`` samples; ``IMAGE_CACHE`` frames, as the camera publishers);
``put_plain_small`` and ``put_cached_small`` time ``Publisher.put`` at 1 kHz without and with
one, in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FRAME_BYTES = 640 * 480 * 3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# -- echo servers (run in a child process) ------------------------------------------------------
def serve_runtime(endpoint: str) -> None:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from schemas import force_pb2
    from services.runtime import IMAGE_CACHE, Service, ServiceSettings, run_service

    class Echo(Service[ServiceSettings]):
        name = "bench_echo"
        settings_type = ServiceSettings

        def setup(self) -> None:
            self.small = self.publisher("bench/pong_small", force_pb2.WrenchStamped, express=True)
            # frames keep what every camera publisher keeps (sim, vision), not 2048 of them
            self.big = self.publisher("bench/pong_frame", CompressedImage, express=True,
                                      cache=IMAGE_CACHE)
            self.subscribe("bench/ping_small", force_pb2.WrenchStamped, self.small.put, queue=16)
            self.subscribe("bench/ping_frame", CompressedImage, self.big.put, queue=4,
                           check_finite=False)

    run_service(Echo, ["--set", f"zenoh.connect=['{endpoint}']", "--set", "log_level=WARNING"])


def serve_raw_zenoh(endpoint: str) -> None:
    import zenoh

    from services.runtime.bus import open_session
    from services.runtime.settings import ZenohSettings

    s = open_session(ZenohSettings(mode="client", connect=[endpoint]))
    pubs = {n: s.declare_publisher(f"raw/pong_{n}", express=True) for n in ("small", "frame")}
    subs = {n: s.declare_subscriber(f"raw/ping_{n}", zenoh.handlers.FifoChannel(16))
            for n in ("small", "frame")}

    def relay(n: str) -> None:
        for sample in subs[n].handler:
            pubs[n].put(sample.payload.to_bytes())

    for n in ("small", "frame"):
        threading.Thread(target=relay, args=(n,), daemon=True).start()
    threading.Event().wait()


def serve_udp(port: int) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    while True:
        data, addr = sock.recvfrom(2048)
        sock.sendto(data, addr)


def serve_tcp(port: int) -> None:
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(1)
    conn, _ = srv.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    with contextlib.suppress(ConnectionError):  # the client closed: its round trips are done
        while True:
            head = _recv_exact(conn, 4)
            body = _recv_exact(conn, struct.unpack("<I", head)[0])
            conn.sendall(head + body)


def _recv_exact(conn: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = conn.recv(min(1 << 20, n - len(buf)))
        if not chunk:
            raise ConnectionError("peer closed")
        buf += chunk
    return bytes(buf)


# -- clients ---------------------------------------------------------------------------------
def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {"p50_us": round(float(np.percentile(a, 50)), 1),
            "p99_us": round(float(np.percentile(a, 99)), 1), "n": len(a)}


def _zenoh_pingpong(session: Any, paths: dict[str, tuple[str, Any]], n: int,
                    warmup: int) -> dict[str, list[float]]:
    """Round trips (s) per path (name: (pong key, put)), interleaved: one of each per step, in
    turns first, so that a change of the box's load falls on every path alike."""
    got = threading.Event()
    subs = [session.declare_subscriber(pong, lambda s: got.set()) for pong, _ in paths.values()]
    times: dict[str, list[float]] = {name: [] for name in paths}
    names = list(paths)
    for i in range(n + warmup):
        for name in names[i % len(names):] + names[:i % len(names)]:
            got.clear()
            t0 = time.perf_counter()
            paths[name][1]()
            if not got.wait(2.0):
                continue  # lost (first-message race); not counted
            if i >= warmup:
                times[name].append(time.perf_counter() - t0)
    for sub in subs:
        sub.undeclare()
    return times


def _put_cost(client: Any, sink: Any, msg: Any, cache: int, n: int) -> list[float]:
    """Seconds per ``Publisher.put`` of ``msg`` at 1 kHz to one subscriber (another session)."""
    from services.runtime.bus import Publisher

    topic = f"bench/put_cache{cache}"
    sub = sink.declare_subscriber(f"tdacm/acm1/{topic}", lambda _sample: None)
    pub = Publisher(client, "acm1", topic, type(msg), cache=cache)
    time.sleep(0.5)
    times: list[float] = []
    t_next = time.perf_counter()
    for _ in range(n):
        t0 = time.perf_counter()
        pub.put(msg)
        times.append(time.perf_counter() - t0)
        t_next += 1e-3
        time.sleep(max(0.0, t_next - time.perf_counter()))
    pub.undeclare()
    sub.undeclare()
    return times


def _serve(mode: str, arg: str | None) -> None:
    """A child process: the echo side of one round trip (``mode``: runtime, raw, udp, tcp)."""
    {"runtime": serve_runtime, "raw": serve_raw_zenoh}.get(mode, lambda a: None)(arg)
    if mode == "udp":
        serve_udp(int(arg or 0))
    if mode == "tcp":
        serve_tcp(int(arg or 0))


def _zenoh_rounds(client: Any, small: Any, frame: Any, n_small: int, n_frames: int,
                  warm: int) -> dict[str, Any]:
    """Ping-pong round trips through the runtime's publishers and through raw Zenoh with the
    same bytes, small and frame, interleaved (us)."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from schemas import force_pb2
    from services.runtime.bus import Publisher

    results: dict[str, Any] = {}
    p_small = Publisher(client, "acm1", "bench/ping_small", force_pb2.WrenchStamped, express=True)
    p_frame = Publisher(client, "acm1", "bench/ping_frame", CompressedImage, express=True)
    raw_small = client.declare_publisher("raw/ping_small", express=True)
    raw_frame = client.declare_publisher("raw/ping_frame", express=True)
    # raw Zenoh: the same bytes, encoded on each put as the runtime's publisher does
    for size, n, w, rt_put, raw_put in (
            ("small", n_small, warm, lambda: p_small.put(small),
             lambda: raw_small.put(small.SerializeToString())),
            ("frame", n_frames, 10, lambda: p_frame.put(frame),
             lambda: raw_frame.put(frame.SerializeToString()))):
        times = _zenoh_pingpong(client, {
            "runtime": (f"tdacm/acm1/bench/pong_{size}", rt_put),
            "raw_zenoh": (f"raw/pong_{size}", raw_put)}, n, w)
        for name, ts in times.items():
            results[f"{name}_{size}"] = _stats(ts)
    return results


def _socket_rounds(small_bytes: bytes, frame: Any, udp_port: int, tcp_port: int, n_small: int,
                   n_frames: int, warm: int) -> dict[str, Any]:
    """The floor: small datagrams over UDP and length-prefixed frames over TCP (us)."""
    u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    u.settimeout(2.0)
    ts = []
    for i in range(n_small + warm):
        t0 = time.perf_counter()
        u.sendto(small_bytes, ("127.0.0.1", udp_port))
        u.recvfrom(2048)
        if i >= warm:
            ts.append(time.perf_counter() - t0)
    results = {"udp_small": _stats(ts)}
    t = socket.create_connection(("127.0.0.1", tcp_port))
    t.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    ts = []
    for i in range(n_frames + 10):
        t0 = time.perf_counter()
        body = frame.SerializeToString()
        t.sendall(struct.pack("<I", len(body)) + body)
        head = _recv_exact(t, 4)
        _recv_exact(t, struct.unpack("<I", head)[0])
        if i >= 10:
            ts.append(time.perf_counter() - t0)
    results["tcp_frame"] = _stats(ts)
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--small", type=int, default=2000, help="64 B round trips")
    parser.add_argument("--frames", type=int, default=150, help="640x480 RGB round trips")
    parser.add_argument("--puts", type=int, default=3000,
                        help="1 kHz puts timed with and without a recovery cache")
    parser.add_argument("--serve", help=argparse.SUPPRESS)
    parser.add_argument("--arg", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve:
        _serve(args.serve, args.arg)
        return 0
    logging.basicConfig(level=logging.WARNING)
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from schemas import force_pb2
    from services.runtime.bus import open_session
    from services.runtime.settings import ZenohSettings

    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    me = [sys.executable, str(Path(__file__).resolve())]
    children = [subprocess.Popen([*me, "--serve", "router_unused"], stdout=subprocess.DEVNULL)]
    router = open_session(ZenohSettings(mode="router", connect=[], listen=[endpoint]))
    udp_port, tcp_port = _free_port(), _free_port()
    for mode, arg in (("runtime", endpoint), ("raw", endpoint), ("udp", str(udp_port)),
                      ("tcp", str(tcp_port))):
        children.append(subprocess.Popen([*me, "--serve", mode, "--arg", arg]))
    try:
        time.sleep(2.0)
        client = open_session(ZenohSettings(mode="client", connect=[endpoint]))
        small = force_pb2.WrenchStamped()
        small.header.frame_id = "ft"
        small.wrench.linear.z = 2.5
        small_bytes = small.SerializeToString()
        small_bytes += b"\0" * 0  # ~64 B with the header and attachment
        frame = CompressedImage(format="rgb8", data=bytes(FRAME_BYTES))
        results: dict[str, Any] = {"small_payload_bytes": len(small_bytes) + 16,
                                   "frame_payload_bytes": frame.ByteSize()}
        warm = 50
        results |= _zenoh_rounds(client, small, frame, args.small, args.frames, warm)
        results |= _socket_rounds(small_bytes, frame, udp_port, tcp_port, args.small,
                                  args.frames, warm)
        # the cost of a recovery cache on the publishing thread (services/runtime/bus.py)
        results["put_plain_small"] = _stats(_put_cost(client, router, small, 0, args.puts))
        results["put_cached_small"] = _stats(_put_cost(client, router, small, 2048, args.puts))
        results["put_cached_minus_plain_p50_us"] = round(
            results["put_cached_small"]["p50_us"] - results["put_plain_small"]["p50_us"], 1)
        for size in ("small", "frame"):
            rt, raw = results[f"runtime_{size}"], results[f"raw_zenoh_{size}"]
            results[f"ratio_runtime_over_raw_{size}_p50"] = round(rt["p50_us"] / raw["p50_us"], 2)
            results[f"ratio_runtime_over_raw_{size}_p99"] = round(rt["p99_us"] / raw["p99_us"], 2)
        results["goal_ratio_p50"] = {"small": 1.2, "frame": 1.3}
        client.close()
        print(json.dumps(results, indent=2))
    finally:
        for c in children:
            c.kill()
        router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
