"""Unsigned and wrongly signed MAVLink commands against a signed link (JSON; issue 17's
"unsigned MAVLink command" row of benchmarks/faults.py).

Real processes on loopback: a Zenoh router, the PX4-like autopilot emulator with a signing key
(``signing_required``), hovering armed, and the vehicle service with the same key, flying
OFFBOARD on a ``vehicle/cmd`` stream (with ``safety/state`` OK at 10 Hz). Then an attacker on
the autopilot's UDP port sends, unsigned and then signed with another key, the commands that
would hurt most: a forced disarm in the air (21196), LAND, POSCTL, and 2 m/s velocity set-points.

Reported: how many were sent, obeyed (the autopilot's state changed: disarmed, left OFFBOARD,
the velocity followed) and counted as refused by the autopilot; how many refused messages were
not the attackers' (the service's own, signed: data lost); and what signing costs: the
COMMAND_ACK round trip of a signed client to a signed emulator against an unsigned pair (both
idle, measured in turns; median, p99, ms). The goal:
0 obeyed, every one counted, nothing of the service's refused.

    python benchmarks/mavlink_signing.py > mavlink_signing.json
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from schemas import safety_pb2, vehicle_pb2
from services.vehicle.signing import read_key, write_key
from tdacm.devices import mavlink_frames as mf
from tests.support.bus import Bus
from tests.support.procs import start_router, start_service
from tests.support.vehicle_rig import VehicleEmulator

OFFBOARD = mf.px4_custom_mode(mf.Px4MainMode.OFFBOARD)
ATTACK_S = 3.0


def link(port: int, key: bytes | None, sysid: int = 1, compid: int = 191) -> Any:
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                   source_component=compid)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    m.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return m


def heartbeat(m: Any, timeout: float = 5.0, sent: list[int] | None = None) -> Any:
    """The autopilot's next HEARTBEAT (after saying we are here: it forgets silent peers;
    ``sent[0]`` counts our heartbeats)."""
    m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    if sent is not None:
        sent[0] += 1
    while m.recv_match(blocking=False) is not None:
        pass
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)
    if hb is None:
        raise TimeoutError("no HEARTBEAT")
    return hb


def attack(m: Any, duration_s: float) -> int:
    """The harmful commands, at 20 Hz for ``duration_s``; how many were sent."""
    sent, t_end = 0, time.monotonic() + duration_s
    while time.monotonic() < t_end:
        m.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                0, 0, 0, 0, 0)
        m.mav.command_long_send(1, 1, mav.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        m.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                mf.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mf.Px4MainMode.POSCTL,
                                0, 0, 0, 0, 0)
        m.mav.set_position_target_local_ned_send(0, 1, 1, mf.MAV_FRAME_LOCAL_NED,
                                                 mf.TYPEMASK_VELOCITY_YAW_RATE, 0, 0, 0,
                                                 2.0, 0.0, 0.0, 0, 0, 0, 0, 0)
        sent += 4
        time.sleep(0.05)
    return sent


def ack_times_ms(port: int, key: bytes | None, n: int = 100) -> list[float]:
    """Round trip of a harmless command (REQUEST_MESSAGE AUTOPILOT_VERSION) to its ACK."""
    m = link(port, key, sysid=200, compid=1)
    heartbeat(m)
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        m.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        while True:
            a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=2.0)
            if a is None:
                raise TimeoutError("no COMMAND_ACK")
            if a.command == mav.MAV_CMD_REQUEST_MESSAGE:
                break
        out.append((time.perf_counter() - t0) * 1e3)
    m.close()
    return out


def stats(xs: list[float]) -> dict[str, float]:
    xs = sorted(xs)
    return {"median_ms": round(statistics.median(xs), 3),
            "p99_ms": round(xs[min(len(xs) - 1, int(0.99 * len(xs)))], 3), "n": len(xs)}


def _feed(bus: Bus, stop: threading.Event) -> None:
    """The controller's vehicle/cmd (0.2 m/s, ~33 Hz) and the supervisor's OK (~11 Hz)."""
    k = 0
    while not stop.wait(0.03):
        c = vehicle_pb2.VehicleCommand(frame=vehicle_pb2.VehicleCommand.WORLD)
        c.velocity.x = 0.2
        c.header.stamp_ns = time.time_ns()
        bus.publish("vehicle/cmd", c)
        k += 1
        if k % 3 == 0:
            s = safety_pb2.SafetyState(level=safety_pb2.SafetyState.OK)
            s.header.stamp_ns = time.time_ns()
            bus.publish("safety/state", s)


def _go_offboard(bus: Bus, observer: Any, observer_heartbeats: list[int]) -> None:
    """Ask for OFFBOARD until the observer's heartbeat shows it (once the parameters are read)."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        bus.publish("operator/cmd", safety_pb2.OperatorCommand(
            action=safety_pb2.OperatorCommand.OFFBOARD, source="benchmark"))
        hb = heartbeat(observer, sent=observer_heartbeats)
        if hb.custom_mode == OFFBOARD:
            return
    raise TimeoutError("the service never got OFFBOARD")


def _attack_row(name: str, port: int, key: bytes | None, observer: Any,
                observer_heartbeats: list[int]) -> dict[str, Any]:
    """One attacker (unsigned, or signed with ``key``) for ATTACK_S: what it sent and what of
    it the autopilot obeyed, as the observer sees it."""
    attacker = link(port, key)
    t0 = time.monotonic()
    sent = attack(attacker, ATTACK_S)
    dt = time.monotonic() - t0
    hb = heartbeat(observer, sent=observer_heartbeats)
    lp = observer.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2)
    obeyed = {"disarmed": not hb.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED,
              "left_offboard": hb.custom_mode != OFFBOARD,
              "followed_2m_s": lp is not None and lp.vx > 1.0}
    attacker.close()
    return {"fault": name, "sent": sent, "window_s": round(dt, 2),
            "obeyed": sum(obeyed.values()), "obeyed_detail": obeyed,
            "time_to_safe_command_ms": 0.0,  # dropped on receipt, never run
            "peak_force_N": None}  # no arm in this stack


def _attacks(key_a: Path, key_b: Path) -> tuple[list[dict[str, Any]], dict[str, int], int]:
    """The flying stack (router, signed emulator, vehicle service on a fed vehicle/cmd) under
    the two attackers: their rows, the emulator's counters and the observer's heartbeats."""
    rows: list[dict[str, Any]] = []
    router, endpoint = start_router()
    emu = VehicleEmulator("flavor=px4", f"signing_key_file={key_a}", "initial_altitude_m=1.0")
    svc = start_service("vehicle", endpoint, f"url=udpout:127.0.0.1:{emu.port}",
                        f"signing_key_file={key_a}")
    bus = Bus(endpoint)
    stop = threading.Event()
    t = threading.Thread(target=_feed, args=(bus, stop), daemon=True)
    t.start()
    observer_heartbeats = [1]
    try:
        observer = link(emu.port, None, sysid=254, compid=190)
        _go_offboard(bus, observer, observer_heartbeats)
        for name, key in [("unsigned_mavlink_command", None),
                          ("wrong_key_mavlink_command", read_key(key_b))]:
            rows.append(_attack_row(name, emu.port, key, observer, observer_heartbeats))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    finally:
        stop.set()
        t.join()
        counters = emu.close()
        svc.stop()
        bus.close()
        router.stop()
    return rows, counters, observer_heartbeats[0]


def _signing_cost(key_a: Path) -> tuple[dict[str, float], dict[str, float]]:
    """Signing's cost on two idle emulators, one signed, one not, measured in turns: the
    COMMAND_ACK round trip statistics (ms), signed and unsigned."""
    signed_emu, plain_emu = VehicleEmulator("flavor=px4", f"signing_key_file={key_a}"), \
        VehicleEmulator("flavor=px4")
    signed_ms: list[float] = []
    plain_ms: list[float] = []
    try:
        for _ in range(5):
            signed_ms += ack_times_ms(signed_emu.port, read_key(key_a), n=40)
            plain_ms += ack_times_ms(plain_emu.port, None, n=40)
    finally:
        signed_emu.close()
        plain_emu.close()
    return stats(signed_ms), stats(plain_ms)


def run() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory(prefix="tdacm-mavsign-") as d:
        key_a, key_b = Path(d) / "a.key", Path(d) / "b.key"
        write_key(key_a)
        write_key(key_b)
        rows, counters, observer_heartbeats = _attacks(key_a, key_b)
        signed, unsigned = _signing_cost(key_a)
    sent = sum(r["sent"] for r in rows)
    refused = counters["unsigned_refused"] + counters["bad_signature"]
    # what the attackers and the unsigned observer sent: their messages, their heartbeats
    rows.append({"fault": "autopilot_counters", "commands_refused": counters["commands_refused"],
                 "unsigned_refused": counters["unsigned_refused"],
                 "bad_signature": counters["bad_signature"], "attack_messages_sent": sent,
                 # the service's own (signed) messages that were refused: data lost, goal 0
                 "refused_not_from_attackers": refused - (sent + 2 + observer_heartbeats),
                 "service_setpoints_accepted": counters["setpoints"]})
    rows.append({"fault": "signing_cost_command_ack_round_trip", "signed": signed,
                 "unsigned": unsigned})
    return rows


def main() -> int:
    rows = run()
    print(json.dumps({"benchmark": "mavlink_signing", "host": platform.node(),
                      "cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2),
                      "goal": "0 obeyed, every attack command refused and counted",
                      "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
