"""Socket side of the ATI Net F/T: calibration from the device, RDT requests and records.

Bytes are encoded and decoded by :mod:`tdacm.devices.rdt`; this module only moves them.
"""

from __future__ import annotations

import contextlib
import socket
import time
import urllib.error
import urllib.request

from tdacm.devices import netft_cal, rdt
from tdacm.errors import ConfigError, DecodeError


def fetch_config_http(host: str, port: int, timeout_s: float) -> netft_cal.NetFTConfig:
    """GET ``http://host:port/netftapi2.xml`` and decode it."""
    url = f"http://{host}:{port}/netftapi2.xml"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as r:
            return netft_cal.parse_netftapi2(r.read(1 << 20))
    except (urllib.error.URLError, OSError) as e:
        raise ConnectionError(f"cannot read {url}: {e}") from None


def fetch_calibration_tcp(host: str, port: int, timeout_s: float) -> netft_cal.Calibration:
    """READCALINFO over TCP (port 49151 on the device)."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as s:
            s.sendall(netft_cal.pack_calinfo_request())
            buf = b""
            while len(buf) < rdt.CALINFO_RESPONSE.size:
                chunk = s.recv(rdt.CALINFO_RESPONSE.size - len(buf))
                if not chunk:
                    raise DecodeError(f"READCALINFO: connection closed after {len(buf)} bytes")
                buf += chunk
    except OSError as e:
        raise ConnectionError(f"cannot READCALINFO from {host}:{port}: {e}") from None
    return netft_cal.unpack_calinfo_response(buf)[0]


def read_calibration(method: str, host: str, http_port: int, tcp_port: int,
                     timeout_s: float) -> tuple[netft_cal.Calibration, netft_cal.NetFTConfig | None]:
    """Calibration from the device, retried until ``timeout_s``; ConfigError if it never answers."""
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            if method == "http":
                cfg = fetch_config_http(host, http_port, min(2.0, timeout_s))
                return cfg.calibration, cfg
            return fetch_calibration_tcp(host, tcp_port, min(2.0, timeout_s)), None
        except ConnectionError as e:
            last = e
            time.sleep(0.2)
    raise ConfigError(f"no calibration from the Net F/T at {host} ({method}): {last}")


class RdtLink:
    """One UDP socket to the sensor: send commands, receive records."""

    def __init__(self, host: str, rdt_port: int, bind_host: str, bind_port: int) -> None:
        self.dest = (host, rdt_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._timeout: float | None = None
        try:
            self.sock.bind((bind_host, bind_port))
        except OSError as e:
            self.sock.close()
            raise ConfigError(f"cannot bind UDP {bind_host}:{bind_port}: {e}") from None

    def send(self, command: int, sample_count: int = 0) -> None:
        self.sock.sendto(rdt.pack_request(command, sample_count), self.dest)

    def recv(self, timeout_s: float) -> bytes | None:
        """One datagram from the sensor's address, or None after ``timeout_s``."""
        if timeout_s != self._timeout:   # a syscall each: the same timeout every record
            self.sock.settimeout(timeout_s)
            self._timeout = timeout_s
        try:
            data, addr = self.sock.recvfrom(rdt.RECORD.size * rdt.MAX_BUFFERED_RECORDS + 64)
        except TimeoutError:
            return None
        except ConnectionRefusedError:   # ICMP from a sensor that is not (yet) there
            time.sleep(min(timeout_s, 0.05))
            return None
        return data if addr[0] == self.dest[0] else b""

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.send(rdt.RdtCommand.STOP)
        self.sock.close()
