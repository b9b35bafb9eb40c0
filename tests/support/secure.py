"""Helpers for the secured two-machine deploy on loopback (tests/security, benchmarks)."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

from services.cli.certs import generate
from tests.support.procs import REPO, Proc, free_port, tdacm_argv

STACKS = REPO / "tests" / "security" / "stacks"


class Relay:
    """A TCP relay on loopback between the two routers. ``cut``: bytes are read and dropped in
    both directions, nothing is closed (a partition, not a disconnection); ``restore``: the
    connections it held are closed, and new ones flow again."""

    def __init__(self, upstream_port: int) -> None:
        self.up = upstream_port
        self.cut_now = threading.Event()
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = int(self.server.getsockname()[1])
        self.conns: list[socket.socket] = []
        self.lock = threading.Lock()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                down, _ = self.server.accept()
            except OSError:
                return
            if self.cut_now.is_set():  # no route: the handshake never completes
                self.conns.append(down)
                continue
            try:
                upc = socket.create_connection(("127.0.0.1", self.up))
            except OSError:
                down.close()
                continue
            with self.lock:
                self.conns += [down, upc]
            for a, b in ((down, upc), (upc, down)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while data := src.recv(65536):
                if not self.cut_now.is_set():
                    dst.sendall(data)
        with contextlib.suppress(OSError):
            dst.shutdown(socket.SHUT_WR)

    def cut(self) -> None:
        self.cut_now.set()

    def restore(self) -> None:
        with self.lock:
            conns, self.conns = self.conns, []
        for c in conns:
            with contextlib.suppress(OSError):
                c.close()
        self.cut_now.clear()

    def close(self) -> None:
        self.server.close()
        self.restore()


@dataclass
class SplitStack:
    """The two-machine deploy on loopback: tests/security/stacks/split-aircraft.yaml and
    split-ground.yaml, each under its own ``tdacm up`` with its own router, the routers linked
    over mutual TLS through ``relay``, every process with its own certificate from ``certs``.
    ``op``: the ground CLI's ``--tls``/``--connect`` (the operator's certificate)."""

    certs: Path
    relay: Relay
    aport: int
    gport: int
    air_ep: str  # tls/127.0.0.1:<aircraft router>
    ground_ep: str  # tls/127.0.0.1:<ground router>
    op: list[str]
    env: dict[str, str]
    air: Proc
    ground: Proc

    @classmethod
    def start(cls, work: Path, for_s: int, grace_s: float,
              extra_env: dict[str, str] | None = None) -> SplitStack:
        """Certificates in ``work/certs``, the relay, both sides for ``for_s`` s with the
        reference's ``hold`` scenario and ``partition_grace_s`` = ``grace_s`` (plus
        ``extra_env``); returns at once (the caller waits for the stacks to come up)."""
        certs = work / "certs"
        generate(certs, ["localhost", "127.0.0.1"])
        aport, gport = free_port(), free_port()
        relay = Relay(gport)
        env = {"TDACM_CERTS": str(certs), "TDACM_PORT": str(aport),
               "TDACM_GROUND_PORT": str(gport), "TDACM_LINK_PORT": str(relay.port),
               "TDACM_SCENARIO": "hold", "TDACM_PARTITION_GRACE_S": str(grace_s),
               **(extra_env or {})}
        ground_ep, air_ep = f"tls/127.0.0.1:{gport}", f"tls/127.0.0.1:{aport}"
        op = ["--tls", str(certs), "--connect", ground_ep]
        ground = Proc(tdacm_argv("up", str(STACKS / "split-ground.yaml"), "--for", str(for_s)),
                      env=env)
        air = Proc(tdacm_argv("up", str(STACKS / "split-aircraft.yaml"), "--for", str(for_s)),
                   env=env)
        return cls(certs, relay, aport, gport, air_ep, ground_ep, op, env, air, ground)

    def stop(self) -> None:
        """Close the relay, then SIGTERM each side (30 s, then SIGKILL)."""
        self.relay.close()
        for p in (self.air, self.ground):  # aircraft first: its router links to the ground's
            p.signal(signal.SIGTERM)
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
