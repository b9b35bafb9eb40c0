"""The secure ground-aircraft link on loopback: mutual TLS and default-deny access control.

Two real router processes (ground and aircraft, configs from deploy/secure/) and client sessions
with certificates from ``tdacm certs generate``. A denied put is silent for the publisher, so every
check looks at the subscriber side.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
import zenoh.ext

from schemas import force_pb2, vehicle_pb2
from services.cli.certs import generate
from services.runtime.bus import ATTACHMENT, Publisher, open_session
from services.runtime.settings import TlsSettings, ZenohSettings
from tests.support.procs import REPO, Proc, free_port, tdacm_argv, wait_port

SETTLE_S = 0.8


def tls(certs: Path, cn: str, mtls: bool = True) -> TlsSettings:
    return TlsSettings(root_ca=certs / "ca.pem", cert=certs / f"{cn}.pem", key=certs / f"{cn}.key",
                       mtls=mtls)


def router(certs: Path, cn: str, config: str, listen: str, connect: str | None) -> Proc:
    args = ["run", "router", "--set", f"instance={cn}",
            "--set", f"zenoh.config_file={REPO / 'deploy' / 'secure' / config}",
            "--set", f"zenoh.listen=['{listen}']",
            "--set", f"zenoh.connect={[connect] if connect else []}",
            "--set", f"zenoh.tls.root_ca={certs / 'ca.pem'}",
            "--set", f"zenoh.tls.cert={certs / (cn + '.pem')}",
            "--set", f"zenoh.tls.key={certs / (cn + '.key')}"]
    return Proc(tdacm_argv(*args))


@pytest.fixture(scope="module")
def link(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, object]]:
    certs = tmp_path_factory.mktemp("certs")
    generate(certs, ["localhost", "127.0.0.1"])
    gport, aport = free_port(), free_port()
    ground_ep, air_ep = f"tls/localhost:{gport}", f"tls/localhost:{aport}"
    g = router(certs, "ground-router", "ground-router.json5", ground_ep, None)
    wait_port(gport)
    a = router(certs, "aircraft-router", "aircraft-router.json5", air_ep, ground_ep)
    wait_port(aport)
    time.sleep(SETTLE_S)
    yield {"certs": certs, "ground": ground_ep, "air": air_ep, "gport": gport}
    a.stop()
    g.stop()


def client(link: dict[str, object], cn: str, where: str):  # type: ignore[no-untyped-def]
    return open_session(ZenohSettings(mode="client", connect=[str(link[where])],
                                      tls=tls(link["certs"], cn)))  # type: ignore[arg-type]


def collect(session, key: str) -> list[bytes]:  # type: ignore[no-untyped-def]
    got: list[bytes] = []
    session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    return got


def test_peer_without_certificate_cannot_connect(link: dict[str, object]) -> None:
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(ZenohSettings(mode="client", connect=[f"tcp/127.0.0.1:{link['gport']}"]))
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(ZenohSettings(mode="client", connect=[str(link["ground"])],
                                   tls=tls(link["certs"], "ground", mtls=False)))  # type: ignore[arg-type]


def test_only_the_controller_commands_the_vehicle(link: dict[str, object]) -> None:
    onboard_rx = client(link, "onboard", "air")
    ground_rx = client(link, "ground", "ground")
    ground_tx = client(link, "ground", "ground")
    controller_tx = client(link, "controller", "air")
    onboard_tx = client(link, "onboard", "air")
    at_vehicle = collect(onboard_rx, "tdacm/acm1/vehicle/cmd")
    at_arm = collect(onboard_rx, "tdacm/acm1/arm/cmd")
    refs = collect(onboard_rx, "tdacm/acm1/controller/reference")
    at_ground = collect(ground_rx, "tdacm/acm1/vehicle/cmd")
    time.sleep(SETTLE_S)
    for _ in range(10):
        ground_tx.put("tdacm/acm1/vehicle/cmd", b"from-ground")
        ground_tx.put("tdacm/acm1/arm/cmd", b"from-ground")
        ground_tx.put("tdacm/acm1/controller/reference", b"ref")
        onboard_tx.put("tdacm/acm1/arm/cmd", b"from-onboard")
        controller_tx.put("tdacm/acm1/vehicle/cmd", b"from-controller")
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    assert b"from-controller" in at_vehicle and b"from-controller" in at_ground
    assert b"from-ground" not in at_vehicle
    assert at_arm == []  # neither the ground nor a sensor service may command the arm
    assert b"ref" in refs  # the ground may set the reference
    for s in (onboard_rx, ground_rx, ground_tx, controller_tx, onboard_tx):
        s.close()


def test_recovery_caches_work_across_the_link_for_their_own_publishers_only(
        link: dict[str, object]) -> None:
    """A ground recorder recovers lost samples by querying the onboard publishers' caches and
    hears their heartbeats (keys under ``<topic>/@adv/``, which ``tdacm/**`` does not match);
    the ground cannot pose as a caching publisher of a command."""
    onboard = client(link, "onboard", "air")
    ground = client(link, "ground", "ground")
    beats = collect(ground, "tdacm/acm1/force/wrench/@adv/**")
    pub = Publisher(onboard, "acm1", "force/wrench", force_pb2.WrenchStamped, cache=16)
    fake = Publisher(ground, "acm1", "vehicle/cmd", vehicle_pb2.VehicleCommand, cache=16)
    fake_beats = collect(onboard, "tdacm/acm1/vehicle/cmd/@adv/**")
    time.sleep(SETTLE_S)
    for _ in range(5):
        pub.put(force_pb2.WrenchStamped())
        fake.put(vehicle_pb2.VehicleCommand())
        time.sleep(0.01)
    time.sleep(SETTLE_S)  # longer than the heartbeat period
    # the recovery query is the history query's: ask each cache for what it holds
    assert _cached(ground, "tdacm/acm1/force/wrench") == [1, 2, 3, 4, 5]
    assert beats, "no heartbeat of the onboard cache reached the ground"
    assert fake_beats == []
    assert _cached(onboard, "tdacm/acm1/vehicle/cmd") == []
    for s in (onboard, ground):
        s.close()


def _cached(session, key: str) -> list[int]:  # type: ignore[no-untyped-def]
    """Transport sequences that the caches of ``key``'s publishers return to a new reader."""
    sub = zenoh.ext.declare_advanced_subscriber(
        session, key, zenoh.handlers.FifoChannel(64),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=None, max_samples=16,
                                        max_age=None))
    time.sleep(SETTLE_S)
    seqs = []
    while (s := sub.try_recv()) is not None:
        seqs.append(ATTACHMENT.unpack(s.attachment.to_bytes())[1])
    sub.undeclare()
    return sorted(seqs)
