"""The Net F/T emulator in its own process, driven over real loopback sockets.

Third-party clients (pynetft: HTTP discovery + RDT; NetFT: raw RDT) are run against it, and the
device rules are checked from the client side: the latest start wins, sample counts, buffered
packets, bias, status bits, latch reset, dropped packets, a frozen stream and READCALINFO.
"""

from __future__ import annotations

import itertools
import json
import socket
import subprocess
import sys
import urllib.request
from collections.abc import Iterator

import numpy as np
import pytest

from services.force.netft import fetch_calibration_tcp
from tdacm.devices import netft_cal, rdt

WRENCH = [0.001, -0.002, 0.0005, 0.25, -0.5, 1.5]   # [tx ty tz (N m); fx fy fz (N)]
RECV_TIMEOUT_S = 2.0


class Emu:
    def __init__(self, *sets: str) -> None:
        args = [sys.executable, "-m", "services.force.emulator", "--set", "log_level=WARNING",
                "--set", f"wrench={WRENCH}", *[a for s in sets for a in ("--set", s)]]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"emulator did not start: rc={self.proc.wait(5)}")
        self.ports = json.loads(line)

    def http(self, path: str) -> bytes:
        url = f"http://127.0.0.1:{self.ports['http_port']}{path}"
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.read()  # type: ignore[no-any-return]

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


@pytest.fixture(scope="module")
def emu() -> Iterator[Emu]:
    e = Emu("rate_hz=1000", "force_unit=N", "torque_unit=N-mm", "buffer_records=8")
    yield e
    e.close()


class Client:
    """A raw RDT client on its own loopback UDP socket."""

    def __init__(self, emu: Emu) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(RECV_TIMEOUT_S)
        self.dest = ("127.0.0.1", emu.ports["rdt_port"])

    def send(self, cmd: int, count: int = 0) -> None:
        self.sock.sendto(rdt.pack_request(cmd, count), self.dest)

    def recv(self) -> list[rdt.RdtRecord]:
        return rdt.unpack_records(self.sock.recv(65536))

    def take(self, n: int) -> list[rdt.RdtRecord]:
        out: list[rdt.RdtRecord] = []
        while len(out) < n:
            out += self.recv()
        return out

    def drain(self, quiet_s: float = 0.15) -> int:
        self.sock.settimeout(quiet_s)
        n = 0
        try:
            while True:
                n += len(self.recv())
        except TimeoutError:
            return n
        finally:
            self.sock.settimeout(RECV_TIMEOUT_S)

    def close(self) -> None:
        self.send(rdt.RdtCommand.STOP)
        self.sock.close()


@pytest.fixture
def client(emu: Emu) -> Iterator[Client]:
    emu.http("/tdacm/fault?clear=1")
    c = Client(emu)
    yield c
    c.close()


def test_pynetft_reads_calibrated_si_values(emu: Emu) -> None:
    from pynetft import Client as NetFTClient
    from pynetft import Config

    cfg = Config(sensor_host="127.0.0.1", rdt_port=emu.ports["rdt_port"],
                 http_port=emu.ports["http_port"], receive_timeout=1.0)
    with NetFTClient(cfg) as c:
        it = c.samples(timeout=RECV_TIMEOUT_S)
        samples = [next(it) for _ in range(300)]
        health = c.health()
        c.bias()                                   # RDT 0x0042 from the third-party client
        tared = next(s for s in itertools.islice(it, 3000) if s.raw_wrench == (0,) * 6)
    emu.http("/tdacm/fault?clear=1")               # un-bias the shared emulator
    assert tared.force == (0.0, 0.0, 0.0)
    s = samples[-1]
    assert (s.force_unit.value, s.torque_unit.value) == ("N", "N-mm")
    np.testing.assert_allclose(s.force, WRENCH[3:], atol=1e-6)
    np.testing.assert_allclose(np.array(s.torque) * 1e-3, WRENCH[:3], atol=1e-9)  # N-mm -> N m
    seqs = np.array([x.rdt_sequence for x in samples])
    assert np.all(np.diff(seqs) >= 1)
    # on a loaded 2-core box the client's socket may overflow; it must then say so itself
    assert int(np.sum(np.diff(seqs) - 1)) <= health.lost_count + health.python_queue_dropped_count
    assert health.fault_code.value == "none" and health.malformed_count == 0
    assert health.ft_stall_count == 0 and health.out_of_order_count == 0


def test_netft_package_streams_counts(emu: Emu) -> None:
    from NetFT import Sensor

    sensor = Sensor("127.0.0.1")
    sensor.sock.connect(("127.0.0.1", emu.ports["rdt_port"]))  # its port is fixed to 49152
    sensor.sock.settimeout(RECV_TIMEOUT_S)
    try:
        counts = sensor.getMeasurement()
    finally:
        sensor.sock.close()
    cal = netft_cal.Calibration(1e6, 1e3, "N", "N-mm")
    np.testing.assert_allclose(netft_cal.counts_to_wrench(cal, counts), WRENCH, atol=1e-6)


def test_latest_start_wins(emu: Emu, client: Client) -> None:
    client.send(rdt.RdtCommand.START_REALTIME)
    first = client.take(20)
    assert [r.rdt_sequence for r in first[:5]] == [1, 2, 3, 4, 5]
    other = Client(emu)
    try:
        other.send(rdt.RdtCommand.START_REALTIME)
        assert other.take(20)[0].rdt_sequence == 1
        client.drain(0.1)                       # what was in flight before the switch
        other.take(10)
        assert client.drain(0.2) == 0           # the stream moved to the latest client
    finally:
        other.close()


def test_sample_count_then_silence_and_ft_sequence_at_7khz(client: Client) -> None:
    client.send(rdt.RdtCommand.START_REALTIME, 25)
    recs = client.take(25)
    assert client.drain() == 0
    assert [r.rdt_sequence for r in recs] == list(range(1, 26))
    steps = np.diff([r.ft_sequence for r in recs])
    assert np.all(steps >= 1) and np.median(steps) == 7   # 7000 Hz internal / 1000 Hz output


def test_buffered_streaming_packs_records(client: Client) -> None:
    client.send(rdt.RdtCommand.START_BUFFERED)
    packets = [client.recv() for _ in range(10)]
    assert {len(p) for p in packets} == {8}          # comrdtbsiz records per packet
    seqs = [r.rdt_sequence for p in packets for r in p]
    assert seqs == list(range(1, 81))


def test_bias_zeroes_the_reading(client: Client) -> None:
    client.send(rdt.RdtCommand.SET_BIAS)
    client.send(rdt.RdtCommand.START_REALTIME)
    assert client.take(5)[-1].counts == (0, 0, 0, 0, 0, 0)


def test_status_bits_then_latch_reset(emu: Emu, client: Client) -> None:
    emu.http("/tdacm/fault?status=0x00030000")       # saturation + monitor latch
    client.send(rdt.RdtCommand.START_REALTIME)
    assert client.take(3)[-1].status == 0x80030000
    assert netft_cal.parse_netftapi2(emu.http("/netftapi2.xml")).status == 0x80030000
    client.send(rdt.RdtCommand.RESET_LATCH)
    for _ in range(3000):                            # bounded: ~3 s of records
        status = client.recv()[-1].status
        if status != 0x80030000:
            break
    assert status == 0x80020000


def test_dropped_packets_show_as_sequence_gaps(emu: Emu, client: Client) -> None:
    emu.http("/tdacm/fault?drop=0.3")
    client.send(rdt.RdtCommand.START_REALTIME)
    recs = client.take(200)
    missing = sum(rdt.sequence_step(a.rdt_sequence, b.rdt_sequence).missing
                  for a, b in itertools.pairwise(recs))
    assert 0.15 < missing / (missing + len(recs)) < 0.45


def test_frozen_stream_stalls_ft_sequence(emu: Emu, client: Client) -> None:
    emu.http("/tdacm/fault?freeze=1")
    client.send(rdt.RdtCommand.START_REALTIME)
    recs = client.take(30)[-20:]
    assert len({r.ft_sequence for r in recs}) == 1
    assert len({r.rdt_sequence for r in recs}) == 20   # packets still flow


def test_readcalinfo_over_tcp_matches_the_xml_page(emu: Emu) -> None:
    with socket.create_connection(("127.0.0.1", emu.ports["tcp_port"]), timeout=5) as s:
        s.sendall(netft_cal.pack_calinfo_request())
        buf = b""
        while len(buf) < 24:
            buf += s.recv(24 - len(buf))
    cal, _ = netft_cal.unpack_calinfo_response(buf)
    assert cal == netft_cal.parse_netftapi2(emu.http("/netftapi2.xml")).calibration
    # the service's own READCALINFO path reads the same
    assert fetch_calibration_tcp("127.0.0.1", emu.ports["tcp_port"], 5.0) == cal


def test_noise_is_the_seeded_normal_stream_rounded_per_record() -> None:
    # 600 records cross the emulator's blocks of drawn noise (services/force/emulator.py): each
    # record's counts are the wrench's plus the next six normal draws of default_rng(seed),
    # rounded half to even, with no draw skipped or repeated
    e = Emu("rate_hz=1000", "force_unit=N", "torque_unit=N-mm", "noise_counts=1000", "seed=7")
    c = Client(e)
    try:
        c.send(rdt.RdtCommand.START_REALTIME, 600)
        recs = c.take(600)
    finally:
        c.close()
        e.close()
    assert [r.rdt_sequence for r in recs] == list(range(1, 601))
    w = np.array(WRENCH)
    clean = np.rint(np.concatenate((w[3:] * 1e6, w[:3] * 1e6)))  # N at 1e6/N, N m at 1e3/N mm
    noise = np.rint(np.random.default_rng(7).normal(0.0, 1000.0, (600, 6)))
    np.testing.assert_array_equal(np.array([r.counts for r in recs]), clean + noise)
