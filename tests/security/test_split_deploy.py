"""The two-machine deploy on loopback, secured end to end: an aircraft stack and a ground stack,
each under its own ``tdacm up`` with its own router, the routers linked over mutual TLS, every
process with its own certificate and both routers enforcing the shipped default-deny ACL.

The aircraft side is tests/security/stacks/split-aircraft.yaml (the sim standing in for the
device services, as elsewhere in tests/deploy), the ground side split-ground.yaml (the reference,
which the controller follows across the link). From the ground, over TLS, with the operator's
certificate: ``tdacm operator reset`` arms the supervisor (OK only on the operator's reset, as
on the aircraft), the loop closes (the controller steps on the sim's lines and wrench and the
ground's reference, and moves the UAV), ``tdacm estop`` trips it and the supervisor acts (a
latched non-OK state naming the e-stop, the controller in safe mode, the UAV held). An e-stop
release from an identity that may not send one is dropped; a peer without a certificate, or with
one from another CA, is refused.

The link between the routers runs through a relay that the test can cut without closing
anything (a radio out of range: no reset, the Zenoh lease still running), for the partition:
the ground's heartbeat (``groundlink``) stops coming, the supervisor holds, retreats after its
grace period, and stays latched until the operator resets it once the link is back.
"""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from schemas import controller_pb2, safety_pb2, vehicle_pb2
from services.cli.certs import generate
from services.recorder.logtools import log_info
from services.runtime.bus import Publisher, decode, key, open_session
from services.runtime.settings import ZenohSettings
from tdacm.errors import DecodeError
from tests.support.procs import REPO, tdacm_argv
from tests.support.secure import SplitStack

GRACE_S = 2.0  # the supervisor's partition_grace_s here (operator_timeout_s: 0.5 s)
L = safety_pb2.SafetyState


class Watch:
    """An observer session (read-only identity) at one router: decoded messages per topic."""

    def __init__(self, endpoint: str, certs: Path) -> None:
        self.session = open_session(ZenohSettings(mode="client", connect=[endpoint],
                                                  tls_dir=certs, identity="observer"))
        self.subs: list[Any] = []

    def queue(self, topic: str, msg_type: Any) -> queue.Queue[Any]:
        q: queue.Queue[Any] = queue.Queue()

        def on(sample: Any) -> None:
            with contextlib.suppress(DecodeError):  # only our own types come on these keys
                q.put(decode(msg_type, sample.payload.to_bytes(), str(sample.encoding)))
        self.subs.append(self.session.declare_subscriber(key("acm1", topic), on))
        return q

    def close(self) -> None:
        self.session.close()


def wait(q: queue.Queue[Any], pred: Any, timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        try:
            m = q.get(timeout=left)
        except queue.Empty:
            break
        if pred(m):
            return m
    raise AssertionError(f"no {what} within {timeout_s} s")


def cli(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(tdacm_argv(*args), capture_output=True, text=True, timeout=timeout_s,
                          cwd=REPO)


Q = queue.Queue[Any]


def _watches(stack: SplitStack) -> tuple[Watch, Watch]:
    """Observers at the aircraft's and the ground's router, once the routers and the
    launcher's TLS session are up."""
    deadline = time.monotonic() + 60
    while True:
        try:
            return Watch(stack.air_ep, stack.certs), Watch(stack.ground_ep, stack.certs)
        except Exception:
            assert time.monotonic() < deadline, (stack.air.output()[-3000:]
                                                 + stack.ground.output()[-2000:])
            time.sleep(0.5)


def _reset_closes_the_loop(stack: SplitStack, states: Q, ground_states: Q, status: Q,
                           cmds: Q) -> Any:
    """The operator's reset from the ground arms the supervisor and the loop closes across the
    link; the controller's first status stepped on lines, wrench and the ground's reference."""
    # every service up and the supervisor waiting for the operator (auto_arm=false)
    wait(states, lambda m: m.level == L.HOLD and not m.latched
         and not any(r.startswith("waiting") for r in m.reasons), 90,
         "supervisor ready for the operator's reset\n" + stack.air.output()[-3000:])
    res = cli("operator", "reset", *stack.op)
    assert res.returncode == 0 and "safety/state: OK" in res.stdout, res.stdout + res.stderr
    wait(ground_states, lambda m: m.level == L.OK, 5, "OK seen on the ground")
    # the loop closes across the link: lines + wrench from the sim, the ground's reference
    closed = wait(status, lambda m: m.mode in ("free_flight", "approach", "contact")
                  and m.lines_seq > 0 and m.wrench_seq > 0 and m.reference_seq > 0, 20,
                  "a controller step on lines, wrench and the ground's reference")
    wait(cmds, lambda m: not m.hold, 5, "a moving vehicle/cmd")
    # the read-only tools on the ground see the aircraft's services (identity observer)
    res = cli("health", "--json", "--duration", "1.5", *stack.op)
    assert res.returncode == 0, res.stderr
    seen = {e["service"]: e for e in json.loads(res.stdout)}
    for name in ("aircraft-router", "sim", "vision", "controller", "safety",
                 "recorder_aircraft", "reference", "groundlink", "ground-router"):
        assert seen.get(name, {}).get("alive") and "state" in seen[name], (name, seen)
    return closed


def _estop_trips(stack: SplitStack, states: Q, status: Q, cmds: Q) -> None:
    """The e-stop from the ground CLI, which the supervisor acts on: the controller in safe
    mode, the UAV held (or retreating)."""
    res = cli("estop", "--reason", "split-deploy test", *stack.op)
    assert res.returncode == 0, res.stdout + res.stderr
    tripped = wait(states, lambda m: m.level != L.OK and m.latched
                   and any("e-stop" in r and "split-deploy test" in r for r in m.reasons),
                   5, "the supervisor's e-stop trip")
    assert tripped.level in (L.HOLD, L.RETREAT), tripped
    wait(status, lambda m: m.mode == "safe", 5, "the controller in safe mode")
    time.sleep(0.5)
    while not cmds.empty():
        cmds.get_nowait()
    held = [cmds.get(timeout=5) for _ in range(5)]
    assert all(c.hold or tripped.level == L.RETREAT for c in held), held


def _only_the_operator_releases(stack: SplitStack, watch_air: Watch, states: Q) -> None:
    """An e-stop release and a reset from identities that may not send them never reach the
    aircraft; the operator's own do, and re-arm it."""
    estops = watch_air.queue("safety/estop", safety_pb2.EStop)
    ops = watch_air.queue("operator/cmd", safety_pb2.OperatorCommand)
    time.sleep(0.3)
    # (in process: the same sessions and publishers as tdacm estop/operator, fewer starts)
    forgers = [open_session(ZenohSettings(mode="client", connect=[stack.ground_ep],
                                          tls_dir=stack.certs, identity=cn))
               for cn in ("reference", "recorder")]
    release = Publisher(forgers[0], "acm1", "safety/estop", safety_pb2.EStop)
    reset = Publisher(forgers[1], "acm1", "operator/cmd", safety_pb2.OperatorCommand)
    time.sleep(0.3)
    for _ in range(5):
        release.put(safety_pb2.EStop(engaged=False, source="forged"))
        reset.put(safety_pb2.OperatorCommand(
            action=safety_pb2.OperatorCommand.RESET_SAFETY, source="forged"))
        time.sleep(0.05)
    time.sleep(0.5)
    for f in forgers:
        f.close()
    assert estops.empty() and ops.empty(), "a forged operator command reached the aircraft"
    while not states.empty():
        states.get_nowait()
    still = states.get(timeout=5)
    assert still.level != L.OK and still.latched, still
    assert cli("estop", "--release", *stack.op).returncode == 0
    wait(estops, lambda m: not m.engaged, 5, "the operator's e-stop release")
    res = cli("operator", "reset", *stack.op)
    assert res.returncode == 0 and "safety/state: OK" in res.stdout, res.stdout + res.stderr
    assert ops.get(timeout=1).action == safety_pb2.OperatorCommand.RESET_SAFETY


def _strangers_refused(stack: SplitStack, tmp_path: Path) -> None:
    """No certificate, or one from another CA: refused at the door."""
    res = cli("estop", "--release", "--connect", f"tcp/127.0.0.1:{stack.gport}")
    assert res.returncode == 2 and "cannot join the bus" in res.stderr, res.stderr
    rogue = tmp_path / "rogue"
    generate(rogue, ["localhost", "127.0.0.1"], identities=("operator",))
    # the rogue operator trusts the real CA, but its certificate is signed by its own
    (rogue / "ca.pem").write_bytes((stack.certs / "ca.pem").read_bytes())
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(ZenohSettings(mode="client", connect=[stack.ground_ep], tls_dir=rogue,
                                   identity="operator"))
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(ZenohSettings(mode="client", connect=[stack.air_ep]))


def _partition(stack: SplitStack, states: Q) -> None:
    """The ground-aircraft partition: hold, then retreat after the grace period; latched until
    the operator's reset once the link is back."""
    while not states.empty():
        states.get_nowait()
    t_cut = time.monotonic()
    stack.relay.cut()
    lost = wait(states, lambda m: m.latched, 5, "a trip on the partition")
    t_hold = time.monotonic()
    assert lost.level == L.HOLD, lost  # held, even in contact
    assert any(r.startswith("ground link lost: no operator heartbeat") for r in lost.reasons)
    retreat = wait(states, lambda m: m.level == L.RETREAT, GRACE_S + 5, "the retreat")
    t_retreat = time.monotonic()
    assert any("still lost after" in r for r in retreat.reasons), retreat.reasons
    assert t_retreat - t_hold >= GRACE_S - 0.2, (t_hold - t_cut, t_retreat - t_hold)
    print(f"partition: HOLD {t_hold - t_cut:.3f} s after the cut (timeout 0.5 s), "
          f"RETREAT {t_retreat - t_hold:.3f} s later (grace {GRACE_S} s)")
    stack.relay.restore()  # the link comes back: still latched until the operator's reset
    deadline = time.monotonic() + 30
    while True:
        res = cli("operator", "reset", *stack.op)
        if "safety/state: OK" in res.stdout:
            break
        assert time.monotonic() < deadline, res.stdout + res.stderr
        time.sleep(1.0)


def _recorded(tmp_path: Path) -> None:
    """The onboard recorder (its own identity under the ACL) kept the aircraft's side of it
    all: the supervisor's trips and resets and the ground's heartbeat across the link."""
    (rec,) = (tmp_path / "rec").glob("aircraft_*.mcap")
    info = {t.topic: t for t in log_info(rec).topics}
    assert {"safety/state", "vehicle/cmd", "operator/heartbeat", "operator/cmd"} <= info.keys()
    print({"recording_seq_missing": {k: t.transport_seq_missing for k, t in info.items()
                                     if t.transport_seq_missing}})  # pytest -s


@pytest.mark.timeout(240)
def test_split_deploy_is_secured_end_to_end(tmp_path: Path) -> None:
    stack = SplitStack.start(tmp_path, for_s=200, grace_s=GRACE_S,
                             extra_env={"TDACM_REC_DIR": str(tmp_path / "rec")})
    watch_air = watch_ground = None
    try:
        watch_air, watch_ground = _watches(stack)
        states = watch_air.queue("safety/state", L)
        status = watch_air.queue("controller/status", controller_pb2.ControllerStatus)
        cmds = watch_air.queue("vehicle/cmd", vehicle_pb2.VehicleCommand)
        ground_states = watch_ground.queue("safety/state", L)
        closed = _reset_closes_the_loop(stack, states, ground_states, status, cmds)
        _estop_trips(stack, states, status, cmds)
        _only_the_operator_releases(stack, watch_air, states)
        _strangers_refused(stack, tmp_path)
        assert closed.reference_seq > 0
        _partition(stack, states)
    finally:
        for w in (watch_air, watch_ground):
            if w is not None:
                w.close()
        stack.stop()
    assert stack.air.popen.returncode == 0, stack.air.output()[-3000:]
    assert stack.ground.popen.returncode == 0, stack.ground.output()[-3000:]
    _recorded(tmp_path)
