"""Hardware in the loop: the autopilot emulator with ``source: bus`` reports the ``uav`` of
``sim/truth`` in its MAVLink telemetry (NED/FRD) and publishes the velocity it follows as
``tdacm.v1.VehicleCommand`` in ``world`` for the simulator."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from schemas import sim_pb2, vehicle_pb2
from tdacm.devices import mavlink_frames as mf
from tests.support.bus import Bus

TOL = 1e-3
VEL_TOL = 1e-3
YAW = 0.5  # rad about world z
TIMEOUT_S = 20.0  # generous: only a failing run waits it out


def test_bus_source_telemetry_from_truth_and_followed_velocity(zenoh_router: str,
                                                               bus: Bus) -> None:
    argv = [sys.executable, "-m", "services.cli.main", "run", "vehicle.emulator",
            "--log-level", "WARNING", "--set", "source=bus",
            "--set", f"zenoh.connect=['{zenoh_router}']", "--set", "initial_altitude_m=1.0",
            "--set", "rc_offboard_switch=true"]
    hil = bus.subscribe("hil/vehicle/cmd", vehicle_pb2.VehicleCommand)  # from the first one
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    stop = threading.Event()

    def truth() -> None:
        m = sim_pb2.SimTruth()
        m.uav.position.x, m.uav.position.y, m.uav.position.z = 1.0, 2.0, 3.0
        m.uav.orientation.z, m.uav.orientation.w = math.sin(YAW / 2), math.cos(YAW / 2)
        m.uav_twist.linear.x = 0.4  # forward, body FLU
        m.uav_twist.angular.z = 0.1
        while not stop.wait(0.02):
            bus.publish("sim/truth", m)

    t = threading.Thread(target=truth, daemon=True)
    t.start()
    try:
        assert proc.stdout is not None
        port = json.loads(proc.stdout.readline())["port"]
        link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                          source_component=191)
        link.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                0, 0, 0)
        # Position mode (hovering, armed by the pilot), no set-point sent yet: the sim must hold
        assert hil.get(timeout=TIMEOUT_S).hold

        def recv(type_: str, pred=lambda m: True):  # type: ignore[no-untyped-def]
            deadline = time.monotonic() + TIMEOUT_S
            while time.monotonic() < deadline:
                link.mav.set_position_target_local_ned_send(
                    0, 1, 1, mf.MAV_FRAME_LOCAL_NED, mf.TYPEMASK_VELOCITY_YAW_RATE,
                    0, 0, 0, 0.0, 0.7, 0.0, 0, 0, 0, 0, 0.0)
                m = link.recv_match(type=type_, blocking=True, timeout=0.05)
                if m is not None and pred(m):
                    return m
            raise TimeoutError(type_)

        # world ENU (x east, y north, z up) -> NED (y, x, -z); yaw from north, clockwise
        lp = recv("LOCAL_POSITION_NED", lambda m: abs(m.x - 2.0) < TOL)
        assert (lp.x, lp.y, lp.z) == pytest.approx((2.0, 1.0, -3.0), abs=TOL)
        v_w = (0.4 * math.cos(YAW), 0.4 * math.sin(YAW), 0.0)
        assert (lp.vx, lp.vy, lp.vz) == pytest.approx((v_w[1], v_w[0], 0.0), abs=TOL)
        att = recv("ATTITUDE")
        assert att.yaw == pytest.approx(math.pi / 2 - YAW, abs=TOL) and att.yawspeed == pytest.approx(
            -0.1, abs=TOL)
        # the pilot's offboard switch: OFFBOARD once a set-point is younger than COM_OF_LOSS_T
        hb = recv("HEARTBEAT", lambda m: m.custom_mode == mf.px4_custom_mode(
            mf.Px4MainMode.OFFBOARD))
        assert hb.base_mode & mf.MAV_MODE_FLAG_SAFETY_ARMED
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            link.mav.set_position_target_local_ned_send(
                0, 1, 1, mf.MAV_FRAME_LOCAL_NED, mf.TYPEMASK_VELOCITY_YAW_RATE,
                0, 0, 0, 0.0, 0.7, 0.0, 0, 0, 0, 0, 0.0)
            c = bus.wait_for("hil/vehicle/cmd", vehicle_pb2.VehicleCommand, timeout=TIMEOUT_S)
            if not c.hold or time.monotonic() > deadline:
                break
        assert not c.hold and c.frame == vehicle_pb2.VehicleCommand.WORLD
        # NED east 0.7 m/s is world +x (ENU, the default world_convention)
        assert (c.velocity.x, c.velocity.y, c.velocity.z) == pytest.approx((0.7, 0.0, 0.0),
                                                                           abs=VEL_TOL)
    finally:
        stop.set()
        t.join()
        proc.terminate()
        assert proc.wait(10) == 0
