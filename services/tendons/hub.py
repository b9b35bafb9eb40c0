"""A small socketcand server on loopback: one emulated CAN bus shared by TCP clients and
in-process nodes.

It speaks the socketcand ASCII protocol (linux-can/socketcand ``doc/protocol.md``) as far as
python-can's ``socketcand`` interface uses it::

    server: < hi >                     client: < open can0 >
    server: < ok >                     client: < rawmode >
    server: < ok >
    client: < send 06C 8 0 0 80 3f 0 0 0 0 >      (ID hex, length, bytes hex)
    server: < frame 06C 1734212345.123456 0000803F00000000 >

A frame sent by one client reaches every other client in raw mode and every in-process node
(as on a real bus; the sender does not get its own frame back). The hub counts frames and bits
on the wire (worst-case stuffing) so the bus load can be checked against the bitrate.
"""

from __future__ import annotations

import contextlib
import logging
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from tdacm.devices.odrive import can_frame_bits

log = logging.getLogger(__name__)

GRACE_AFTER_RAWMODE_S = 0.1
"""python-can reads the ``< ok >`` of rawmode with one ``recv``: frames sent at once could
arrive in the same read and break its handshake, so a new client gets frames after this."""


@dataclass(frozen=True)
class Frame:
    """One classical CAN frame: 11- or 29-bit id, up to 8 data bytes, time in s (epoch)."""

    can_id: int
    data: bytes
    extended: bool = False
    timestamp: float = 0.0


FrameHandler = Callable[[Frame], None]


@dataclass
class _Client:
    sock: socket.socket
    addr: tuple[str, int]
    state: str = "no_bus"  # no_bus -> bus (opened) -> raw
    buf: str = ""
    ready_at: float = float("inf")
    lock: threading.Lock = field(default_factory=threading.Lock)


def format_frame(frame: Frame) -> str:
    """``< frame ID SEC.USEC DATA >`` as socketcand sends it in raw mode."""
    cid = f"{frame.can_id:08X}" if frame.extended else f"{frame.can_id:03X}"
    sec = int(frame.timestamp)
    usec = round((frame.timestamp - sec) * 1e6)
    if usec >= 1_000_000:
        sec, usec = sec + 1, usec - 1_000_000
    return f"< frame {cid} {sec}.{usec:06d} {frame.data.hex().upper()} >"


def parse_send(body: str) -> Frame:
    """Parse the inside of ``< send ID LEN B0 B1 ... >`` (``body`` = ``send ID LEN ...``)."""
    parts = body.split()
    if len(parts) < 3 or parts[0] != "send":
        raise ValueError(f"expected 'send ID LEN BYTES', got {body!r}")
    id_txt = parts[1]
    can_id = int(id_txt, 16)
    n = int(parts[2], 16)
    data = bytes(int(b, 16) for b in parts[3:])
    if not 0 <= n <= 8 or len(data) != n:
        raise ValueError(f"expected {n} data bytes (0..8), got {len(data)} in {body!r}")
    extended = len(id_txt) > 3 or can_id > 0x7FF
    return Frame(can_id=can_id, data=data, extended=extended, timestamp=time.time())


class SocketcandHub:
    """A loopback socketcand server for one bus ``channel``; ``port`` 0 picks a free port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, channel: str = "can0",
                 bitrate_bps: float = 1e6) -> None:
        self.channel = channel
        self.bitrate_bps = bitrate_bps
        self._listener = socket.create_server((host, port))
        self.host, self.port = self._listener.getsockname()[:2]
        self._sel = selectors.DefaultSelector()
        self._clients: dict[socket.socket, _Client] = {}
        self._nodes: list[FrameHandler] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames = 0
        self.bits = 0
        self.parse_errors = 0

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> SocketcandHub:
        self._listener.setblocking(False)
        self._sel.register(self._listener, selectors.EVENT_READ)
        self._thread = threading.Thread(target=self._run, name="socketcand-hub", daemon=True)
        self._thread.start()
        log.info("socketcand hub on %s:%d channel %s", self.host, self.port, self.channel)
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            for c in list(self._clients.values()):
                with contextlib.suppress(OSError):
                    c.sock.close()
            self._clients.clear()
        with contextlib.suppress(OSError):
            self._listener.close()
        self._sel.close()

    def __enter__(self) -> SocketcandHub:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- in-process nodes ------------------------------------------------------------------------
    def attach(self, handler: FrameHandler) -> Callable[[Frame], None]:
        """Attach an in-process node; ``handler`` gets every frame sent by others (on the hub
        thread: keep it short). Returns the node's ``send``."""
        with self._lock:
            self._nodes.append(handler)

        def send(frame: Frame) -> None:
            self._deliver(frame, from_node=handler)

        return send

    def clients(self) -> int:
        with self._lock:
            return sum(1 for c in self._clients.values() if c.state == "raw")

    # -- internals -------------------------------------------------------------------------------
    def _deliver(self, frame: Frame, from_client: _Client | None = None,
                 from_node: FrameHandler | None = None) -> None:
        if frame.timestamp == 0.0:
            frame = Frame(frame.can_id, frame.data, frame.extended, time.time())
        line = format_frame(frame).encode("ascii")
        now = time.monotonic()
        with self._lock:
            self.frames += 1
            self.bits += can_frame_bits(len(frame.data), extended=frame.extended)
            targets = [c for c in self._clients.values()
                       if c is not from_client and c.state == "raw" and now >= c.ready_at]
            nodes = [n for n in self._nodes if n is not from_node]
        for c in targets:
            try:
                with c.lock:
                    c.sock.sendall(line)
            except OSError:
                self._drop(c)
        for n in nodes:
            try:
                n(frame)
            except Exception:  # a node's bug must not take the bus down
                log.exception("in-process CAN node failed on frame %03X", frame.can_id)

    def _drop(self, c: _Client) -> None:
        with self._lock:
            if self._clients.pop(c.sock, None) is None:
                return
        with contextlib.suppress(KeyError, ValueError, OSError):
            self._sel.unregister(c.sock)
        with contextlib.suppress(OSError):
            c.sock.close()

    def _reply(self, c: _Client, text: str) -> None:
        try:
            with c.lock:
                c.sock.sendall(text.encode("ascii"))
        except OSError:
            self._drop(c)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                events = self._sel.select(timeout=0.05)
            except OSError:
                break
            for key, _ in events:
                if key.fileobj is self._listener:
                    self._accept()
                else:
                    with self._lock:
                        c = self._clients.get(key.fileobj)  # type: ignore[call-overload]
                    if c is not None:
                        self._read(c)

    def _accept(self) -> None:
        try:
            sock, addr = self._listener.accept()
        except OSError:
            return
        sock.setblocking(True)
        sock.settimeout(1.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        c = _Client(sock=sock, addr=addr)
        with self._lock:
            self._clients[sock] = c
        self._sel.register(sock, selectors.EVENT_READ)
        self._reply(c, "< hi >")

    def _read(self, c: _Client) -> None:
        try:
            chunk = c.sock.recv(4096)
        except (BlockingIOError, TimeoutError):
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._drop(c)
            return
        c.buf += chunk.decode("ascii", errors="replace")
        while True:
            start = c.buf.find("<")
            end = c.buf.find(">", start + 1)
            if start < 0 or end < 0:
                if start < 0:
                    c.buf = ""
                break
            body = c.buf[start + 1:end].strip()
            c.buf = c.buf[end + 1:]
            self._command(c, body)

    def _command(self, c: _Client, body: str) -> None:
        word = body.split(" ", 1)[0] if body else ""
        if c.state == "no_bus":
            if word == "open" and body.split()[1:] == [self.channel]:
                c.state = "bus"
                self._reply(c, "< ok >")
            else:
                self._reply(c, "< error could not open bus >")
        elif word == "rawmode":
            c.state = "raw"
            c.ready_at = time.monotonic() + GRACE_AFTER_RAWMODE_S
            self._reply(c, "< ok >")
        elif word == "send":
            try:
                frame = parse_send(body)
            except ValueError as e:
                self.parse_errors += 1
                log.warning("socketcand client %s: %s", c.addr, e)
                return
            self._deliver(frame, from_client=c)
        elif word in ("echo",):
            self._reply(c, "< echo >")
        else:
            self.parse_errors += 1
            self._reply(c, "< error unknown command >")
