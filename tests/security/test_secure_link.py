"""The secure ground-aircraft link on loopback: mutual TLS and default-deny access control.

Two real router processes (ground and aircraft, the shipped configs deploy/secure/*.json5,
linked router to router over TLS) and client sessions, each with the certificate of one
identity from ``tdacm certs generate``. A denied put is silent for the publisher, so every check
looks at the subscriber side, and each denial is checked beside an allowed sample that took the
same path (so that "nothing arrived" cannot mean "nothing could have").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh
import zenoh.ext

from schemas import force_pb2, safety_pb2, vehicle_pb2
from services.cli.acl import router_config
from services.cli.certs import generate
from services.runtime.bus import ATTACHMENT, Publisher, decode, open_session
from services.runtime.settings import TlsSettings, ZenohSettings
from tests.support.procs import REPO, Proc, free_port, tdacm_argv, wait_port

SETTLE_S = 0.8
Link = dict[str, object]


def tls(certs: Path, cn: str, mtls: bool = True) -> TlsSettings:
    return TlsSettings(root_ca=certs / "ca.pem", cert=certs / f"{cn}.pem", key=certs / f"{cn}.key",
                       mtls=mtls)


def router(certs: Path, cn: str, config: str, listen: str, connect: str | None) -> Proc:
    args = ["run", "router", "--set", f"instance={cn}",
            "--set", f"zenoh.config_file={REPO / 'deploy' / 'secure' / config}",
            "--set", f"zenoh.listen=['{listen}']",
            "--set", f"zenoh.connect={[connect] if connect else []}",
            "--set", f"zenoh.tls_dir={certs}"]
    return Proc(tdacm_argv(*args))


@pytest.fixture(scope="module")
def link(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Link]:
    certs = tmp_path_factory.mktemp("certs")
    generate(certs, ["localhost", "127.0.0.1"])
    gport, aport = free_port(), free_port()
    ground_ep, air_ep = f"tls/127.0.0.1:{gport}", f"tls/127.0.0.1:{aport}"
    g = router(certs, "ground-router", "ground-router.json5", ground_ep, None)
    wait_port(gport)
    a = router(certs, "aircraft-router", "aircraft-router.json5", air_ep, ground_ep)
    wait_port(aport)
    time.sleep(SETTLE_S)
    yield {"certs": certs, "ground": ground_ep, "air": air_ep, "gport": gport, "aport": aport}
    a.stop()
    g.stop()
    assert a.alive() is False and g.alive() is False


@pytest.fixture
def sessions(link: Link) -> Iterator[Callable[[str, str], zenoh.Session]]:
    """``open(identity, "air"|"ground")``: a client session of that identity at that router."""
    opened: list[zenoh.Session] = []

    def open_(cn: str, where: str) -> zenoh.Session:
        s = open_session(ZenohSettings(mode="client", connect=[str(link[where])],
                                       tls=tls(link["certs"], cn)))  # type: ignore[arg-type]
        opened.append(s)
        return s

    yield open_
    for s in opened:
        s.close()


def collect(session: zenoh.Session, key: str) -> list[bytes]:
    got: list[bytes] = []
    session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    return got


def test_the_shipped_router_configs_are_the_identity_table() -> None:
    for side in ("aircraft", "ground"):
        shipped = (REPO / "deploy" / "secure" / f"{side}-router.json5").read_text()
        assert shipped == router_config(side), (
            f"deploy/secure/{side}-router.json5 differs from services/cli/acl.py: "
            f"regenerate it with `tdacm certs acl {side}`")


def test_peer_without_certificate_cannot_connect(link: Link, tmp_path: Path) -> None:
    with pytest.raises(Exception, match="Unable to connect"):  # plaintext on the TLS port
        open_session(ZenohSettings(mode="client", connect=[f"tcp/127.0.0.1:{link['gport']}"]))
    with pytest.raises(Exception, match="Unable to connect"):  # TLS, but no client certificate
        open_session(ZenohSettings(mode="client", connect=[str(link["ground"])],
                                   tls=tls(link["certs"], "operator", mtls=False)))  # type: ignore[arg-type]
    rogue = tmp_path / "rogue"  # a well-formed certificate "safety" from another CA
    generate(rogue, ["localhost", "127.0.0.1"], identities=("safety",))
    own_ca = TlsSettings(root_ca=link["certs"] / "ca.pem",  # type: ignore[operator]
                         cert=rogue / "safety.pem", key=rogue / "safety.key")
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(ZenohSettings(mode="client", connect=[str(link["air"])], tls=own_ca))


def _state(level: int, reason: str) -> safety_pb2.SafetyState:
    return safety_pb2.SafetyState(level=level, reasons=[reason])  # type: ignore[arg-type]


def test_only_the_supervisor_speaks_for_safety(sessions: Callable[[str, str], zenoh.Session]
                                              ) -> None:
    """A forged ``safety/state`` OK from every other identity, onboard or from the ground, is
    dropped at the router; the supervisor's own state reaches readers on both sides."""
    readers = {"vehicle@air": sessions("vehicle", "air"), "tendons@air": sessions("tendons", "air"),
               "observer@ground": sessions("observer", "ground")}
    got: dict[str, list[str]] = {k: [] for k in readers}
    for name, s in readers.items():
        def on(sample: zenoh.Sample, into: list[str] = got[name]) -> None:
            msg = decode(safety_pb2.SafetyState, sample.payload.to_bytes(), str(sample.encoding))
            into.append(msg.reasons[0])
        s.declare_subscriber("tdacm/acm1/safety/state", on)
    forgers = [("controller", "air"), ("sim", "air"), ("vision", "air"), ("force", "air"),
               ("operator", "ground"), ("reference", "ground"), ("recorder", "ground"),
               ("ground-router", "air"), ("aircraft-router", "ground")]
    pubs = [(f"forged by {cn}", Publisher(sessions(cn, where), "acm1", "safety/state",
                                          safety_pb2.SafetyState)) for cn, where in forgers]
    supervisor = Publisher(sessions("safety", "air"), "acm1", "safety/state",
                           safety_pb2.SafetyState)
    time.sleep(SETTLE_S)
    OK = safety_pb2.SafetyState.OK
    for _ in range(10):
        for reason, pub in pubs:
            pub.put(_state(OK, reason))
        supervisor.put(_state(safety_pb2.SafetyState.HOLD, "supervisor"))
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    # the aircraft router's own key relays the aircraft, so on the ground it may say what any
    # onboard identity may say (docs/safety.md, threat model); it can never speak to the aircraft
    relayed = {"observer@ground": {"forged by aircraft-router"}}
    for name, reasons in got.items():
        assert "supervisor" in reasons, f"{name} never got the supervisor's state"
        assert set(reasons) - relayed.get(name, set()) == {"supervisor"}, (
            f"{name} got forged states: {sorted(set(reasons))}")


def test_each_identity_publishes_only_its_own_health(
        sessions: Callable[[str, str], zenoh.Session]) -> None:
    """The supervisor trips on device faults in ``health/*``: nobody may report for another."""
    supervisor = sessions("safety", "air")
    got = collect(supervisor, "tdacm/acm1/health/*")
    force, controller, mocap = (sessions("force", "air"), sessions("controller", "air"),
                                sessions("mocap", "ground"))
    time.sleep(SETTLE_S)
    for _ in range(10):
        force.put("tdacm/acm1/health/force", b"force as force")
        force.put("tdacm/acm1/health/vision", b"force as vision")
        controller.put("tdacm/acm1/health/safety", b"controller as safety")
        mocap.put("tdacm/acm1/health/mocap", b"mocap as mocap")
        mocap.put("tdacm/acm1/health/force", b"mocap as force")
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    ours = {g for g in got if b" as " in g}  # the routers' own health comes too (both sides)
    assert ours == {b"force as force", b"mocap as mocap"}, ours


def test_liveliness_works_under_the_acl_and_cannot_be_forged(
        sessions: Callable[[str, str], zenoh.Session]) -> None:
    """Tokens ``@live/<identity>`` reach liveliness subscribers and queries on both sides, a
    token under another identity's name does not, and a dropped session's token goes away."""
    events: list[tuple[str, str]] = []
    watcher = sessions("safety", "air")
    watcher.liveliness().declare_subscriber(
        "tdacm/acm1/@live/**",
        lambda s: events.append((str(s.key_expr).rsplit("/", 1)[1], str(s.kind).rsplit(".")[-1])),
        history=True)
    controller = sessions("controller", "air")
    reference = sessions("reference", "ground")
    # kept: a token object that is garbage-collected is undeclared
    tokens = [controller.liveliness().declare_token("tdacm/acm1/@live/controller"),
              controller.liveliness().declare_token("tdacm/acm1/@live/vision"),  # forged
              reference.liveliness().declare_token("tdacm/acm1/@live/reference"),
              reference.liveliness().declare_token("tdacm/acm1/@live/safety")]  # forged
    time.sleep(SETTLE_S)
    observer = sessions("observer", "ground")
    alive = sorted(str(r.ok.key_expr).rsplit("/", 1)[1]
                   for r in observer.liveliness().get("tdacm/acm1/@live/**", timeout=2.0) if r.ok)
    routers = ["aircraft-router", "ground-router"]  # each router's own token (tdacm run router)
    assert alive == sorted(["controller", "reference", *routers]), alive
    assert sorted(n for n, k in events if k == "PUT") == sorted(
        ["controller", "reference", *routers]), events
    tokens[0].undeclare()
    time.sleep(SETTLE_S)
    assert ("controller", "DELETE") in events, events


def test_only_the_controller_and_the_supervisor_command_the_vehicle(
        sessions: Callable[[str, str], zenoh.Session]) -> None:
    vehicle = sessions("vehicle", "air")
    at_vehicle = collect(vehicle, "tdacm/acm1/vehicle/cmd")
    at_arm = collect(sessions("tendons", "air"), "tdacm/acm1/arm/cmd")
    at_ground = collect(sessions("observer", "ground"), "tdacm/acm1/vehicle/cmd")
    operator, reference, force = (sessions("operator", "ground"), sessions("reference", "ground"),
                                  sessions("force", "air"))
    controller, safety = sessions("controller", "air"), sessions("safety", "air")
    time.sleep(SETTLE_S)
    for _ in range(10):
        operator.put("tdacm/acm1/vehicle/cmd", b"from-operator")
        reference.put("tdacm/acm1/arm/cmd", b"from-reference")
        force.put("tdacm/acm1/arm/cmd", b"from-force")
        controller.put("tdacm/acm1/vehicle/cmd", b"from-controller")
        safety.put("tdacm/acm1/arm/cmd", b"from-safety")
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    assert set(at_vehicle) == {b"from-controller"} and set(at_ground) == {b"from-controller"}
    assert set(at_arm) == {b"from-safety"}  # the supervisor's takeover hold


def test_ground_operators_send_only_operator_commands_and_the_estop(
        sessions: Callable[[str, str], zenoh.Session]) -> None:
    supervisor = sessions("safety", "air")
    got = {t: collect(supervisor, f"tdacm/acm1/{t}")
           for t in ("operator/cmd", "safety/estop", "controller/reference", "mocap/pose")}
    operator = sessions("operator", "ground")
    foxglove = sessions("foxglove", "ground")  # the Foxglove bridge: a panel's commands
    reference = sessions("reference", "ground")
    time.sleep(SETTLE_S)
    for _ in range(10):
        for t in got:
            operator.put(f"tdacm/acm1/{t}", b"operator")
            foxglove.put(f"tdacm/acm1/{t}", b"foxglove")
        reference.put("tdacm/acm1/controller/reference", b"reference")
        reference.put("tdacm/acm1/safety/estop", b"reference")
        time.sleep(0.05)
    time.sleep(SETTLE_S)
    assert set(got["operator/cmd"]) == {b"operator", b"foxglove"}
    assert set(got["safety/estop"]) == {b"operator", b"foxglove"}
    assert set(got["controller/reference"]) == {b"reference"}
    assert got["mocap/pose"] == []


def test_recovery_caches_work_across_the_link_for_their_own_publishers_only(
        sessions: Callable[[str, str], zenoh.Session]) -> None:
    """A ground recorder recovers lost samples by querying the onboard publishers' caches and
    hears their heartbeats (keys under ``<topic>/@adv/``, which ``tdacm/**`` does not match);
    the ground cannot pose as a caching publisher of a command."""
    force = sessions("force", "air")
    recorder = sessions("recorder", "ground")
    beats = collect(recorder, "tdacm/acm1/force/wrench/@adv/**")
    pub = Publisher(force, "acm1", "force/wrench", force_pb2.WrenchStamped, cache=16)
    fake = Publisher(sessions("operator", "ground"), "acm1", "vehicle/cmd",
                     vehicle_pb2.VehicleCommand, cache=16)
    vehicle = sessions("vehicle", "air")
    fake_beats = collect(vehicle, "tdacm/acm1/vehicle/cmd/@adv/**")
    time.sleep(SETTLE_S)
    for _ in range(5):
        pub.put(force_pb2.WrenchStamped())
        fake.put(vehicle_pb2.VehicleCommand())
        time.sleep(0.01)
    time.sleep(SETTLE_S)  # longer than the heartbeat period
    # the recovery query is the history query's: ask each cache for what it holds
    assert _cached(recorder, "tdacm/acm1/force/wrench") == [1, 2, 3, 4, 5]
    assert beats, "no heartbeat of the onboard cache reached the ground"
    assert fake_beats == []
    assert _cached(vehicle, "tdacm/acm1/vehicle/cmd") == []


def _cached(session: zenoh.Session, key: str) -> list[int]:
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
