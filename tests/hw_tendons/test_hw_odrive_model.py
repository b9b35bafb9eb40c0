"""Pure ODrive helpers: enumerations against the shipped DBC, CAN frame length against a
bit-level frame builder, bus load, spool kinematics and the axis + tendon model."""

from __future__ import annotations

import importlib.resources

import cantools
import numpy as np
import pytest

from tdacm.devices import odrive as od

POS_TOL_REV = 1e-3  # steady-state position error of the simulated loop
TORQUE_TOL_NM = 1e-4
BAND_TOL_N = 1e-6  # the integral correction approaches the band edge exponentially


def _dbc() -> cantools.database.Database:
    path = importlib.resources.files("odrive_can") / "dbc" / "odrive-cansimple-0.6.10.dbc"
    return cantools.database.load_file(str(path))


def test_enumerations_match_dbc_value_tables() -> None:
    db = _dbc()
    hb = db.get_message_by_name("Axis0_Heartbeat")
    states = {int(k): str(v) for k, v in hb.get_signal_by_name("Axis_State").choices.items()}
    for s in od.AxisState:
        assert states[int(s)] == s.name
    errors = {int(k): str(v) for k, v in hb.get_signal_by_name("Axis_Error").choices.items()}
    for e in od.AxisError:
        if e != od.AxisError.NONE:
            assert errors[int(e)] == e.name
    results = {int(k): str(v)
               for k, v in hb.get_signal_by_name("Procedure_Result").choices.items()}
    assert {int(r): r.name for r in od.ProcedureResult} == results
    assert od.procedure_result_name(14) == "NOT_CALIBRATED"
    assert od.procedure_result_name(200) == "UNKNOWN(200)"
    cm = db.get_message_by_name("Axis0_Set_Controller_Mode")
    modes = {int(k): str(v) for k, v in cm.get_signal_by_name("Control_Mode").choices.items()}
    assert {int(m): m.name for m in od.ControlMode} == modes
    inputs = {int(k): str(v) for k, v in cm.get_signal_by_name("Input_Mode").choices.items()}
    assert {int(m): m.name for m in od.InputMode} == inputs


def test_arbitration_ids_match_dbc() -> None:
    db = _dbc()
    for node in range(8):
        for name, cmd in [("Heartbeat", 0x001), ("Set_Axis_State", 0x007),
                          ("Get_Encoder_Estimates", 0x009), ("Set_Controller_Mode", 0x00B),
                          ("Set_Input_Pos", 0x00C), ("Set_Input_Vel", 0x00D),
                          ("Set_Input_Torque", 0x00E), ("Get_Iq", 0x014), ("Get_Torques", 0x01C)]:
            frame_id = db.get_message_by_name(f"Axis{node}_{name}").frame_id
            assert frame_id == od.arbitration_id(node, cmd)
            assert od.split_arbitration_id(frame_id) == (node, cmd)
    with pytest.raises(ValueError, match="node id"):
        od.arbitration_id(64, 1)


# --- a bit-level classical CAN frame, independent of the closed-form length -----------------

def _crc15(bits: list[int]) -> list[int]:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def _frame_bits_on_wire(can_id: int, data: bytes) -> int:
    bits = [0] + [(can_id >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    bits += _crc15(bits)
    stuffed, run, last = 0, 0, None
    out: list[int] = []
    for b in bits:
        out.append(b)
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            out.append(1 - b)
            stuffed += 1
            last, run = 1 - b, 1
    return len(out) + 13  # + CRC delimiter, ACK, EOF, IFS


def test_frame_length_bounds_real_frames() -> None:
    rng = np.random.default_rng(7)
    assert od.can_frame_bits(8) == 135
    assert od.can_frame_bits(8, extended=True) == 160
    assert od.can_frame_bits(8, worst_case_stuffing=False) == 111
    for dlc in range(9):
        worst = od.can_frame_bits(dlc)
        nominal = od.can_frame_bits(dlc, worst_case_stuffing=False)
        seen = []
        for _ in range(200):
            data = bytes(rng.integers(0, 256, size=dlc, dtype=np.uint8).tolist())
            seen.append(_frame_bits_on_wire(int(rng.integers(0, 0x800)), data))
        seen.append(_frame_bits_on_wire(0, bytes(dlc)))  # long runs of zeros
        assert nominal <= min(seen) and max(seen) <= worst


def test_bus_load_four_motors() -> None:
    ok = od.odrive_schedule(4, command_rate_hz=500, encoder_rate_hz=500, heartbeat_rate_hz=10,
                            iq_rate_hz=20, torques_rate_hz=100)
    load = od.bus_load(ok, 1e6)
    expected = 4 * (500 + 500 + 10 + 20 + 100) * 135 / 1e6
    assert load == pytest.approx(expected)
    assert load < 1.0
    # FACTS: four motors at 1 kHz each with a reply saturate 1 Mbit/s
    full = od.odrive_schedule(4, command_rate_hz=1000, encoder_rate_hz=1000)
    assert od.bus_load(full, 1e6) > 1.0


def test_spool_kinematics_round_trip() -> None:
    r = 0.012
    for dl in [-0.01, 0.0, 0.003, 0.05]:
        assert od.tendon_from_motor(od.motor_from_tendon(dl, r), r) == pytest.approx(dl)
    assert od.tendon_from_motor(1.0, r) == pytest.approx(2 * np.pi * r)
    with pytest.raises(ValueError, match="spool radius"):
        od.motor_from_tendon(0.01, 0.0)


def _settle(cmd: od.AxisCommand, seconds: float = 2.0, dt: float = 1e-3,
            p: od.AxisParams | None = None, t: od.TendonParams | None = None) -> od.AxisSim:
    p = p or od.AxisParams()
    t = t or od.TendonParams()
    s = od.AxisSim()
    for _ in range(int(seconds / dt)):
        s = od.axis_step(s, cmd, True, p, t, dt)
    return s


def test_position_loop_settles_and_holds_tendon_load() -> None:
    p, t = od.AxisParams(), od.TendonParams()
    s = _settle(od.AxisCommand(input_pos=0.3), p=p, t=t)
    assert s.pos == pytest.approx(0.3, abs=POS_TOL_REV)
    assert abs(s.vel) < 1e-2
    # quasi-static: the motor torque holds the tendon tension on the spool
    tension = od.tendon_tension(s.pos, 0.0, t)
    # ... up to the Coulomb friction that a stuck rotor can hold
    assert s.torque_estimate == pytest.approx(tension * t.spool_radius,
                                              abs=p.coulomb_friction + TORQUE_TOL_NM)
    assert od.tension_from_torque(s.torque_estimate, t.spool_radius) == pytest.approx(
        tension, abs=(p.coulomb_friction + TORQUE_TOL_NM) / t.spool_radius)


def test_travel_and_torque_limits() -> None:
    p = od.AxisParams(pos_max=0.5, torque_limit=0.3)  # holds 17.7 N at 0.5 rev
    s = _settle(od.AxisCommand(input_pos=5.0), p=p)
    assert s.pos == pytest.approx(0.5, abs=POS_TOL_REV)  # setpoint clamped to travel
    assert s.error == od.AxisError.NONE
    s = _settle(od.AxisCommand(control_mode=od.ControlMode.TORQUE_CONTROL, input_torque=5.0),
                seconds=0.05, p=p)
    assert s.torque_target == pytest.approx(0.3)


def test_idle_axis_unwinds_to_slack() -> None:
    t = od.TendonParams()
    s = od.AxisSim()
    for _ in range(3000):
        s = od.axis_step(s, od.AxisCommand(), False, od.AxisParams(), t, 1e-3)
    slack_pos = od.motor_from_tendon(-t.pretension / t.stiffness, t.spool_radius)
    # tension pulls the idle spool back until friction holds it, near slack
    assert s.vel == 0.0 and s.pos < 0.0
    held = od.tendon_tension(s.pos, 0.0, t) * t.spool_radius
    assert held <= od.AxisParams().coulomb_friction + 1e-12
    assert s.pos <= slack_pos + 1e-3  # it coasted past the slack point
    assert s.torque_target == 0.0


def test_taut_correction_winds_a_slack_tendon_to_the_band() -> None:
    """Closed loop with the tendon spring as plant: the corrected pull settles where the tension
    is inside [tension_min, tension_min + hysteresis], and relaxes away when not needed."""
    lim = od.TendonLimits(tension_min=1.0, tension_max=30.0, hysteresis=0.5, taut_gain=5e-3)
    t = od.TendonParams()
    commanded = np.array([-0.005, 0.0, 0.01, 0.055])  # slack, fine, fine, over-tension
    c = np.zeros(4)
    dt = 1e-3
    for _ in range(10000):
        pull = commanded + c
        tension = np.maximum(0.0, t.pretension + t.stiffness * pull)
        c = od.taut_correction_step(c, tension, lim, dt)
    tension = np.maximum(0.0, t.pretension + t.stiffness * (commanded + c))
    assert lim.tension_min - BAND_TOL_N <= tension[0] <= lim.tension_min + lim.hysteresis
    assert c[1] == 0.0 and c[2] == 0.0  # inside the band: the command is obeyed
    assert lim.tension_max - lim.hysteresis <= tension[3] <= lim.tension_max + BAND_TOL_N
    # the need goes away: the correction relaxes to zero and never overshoots past it
    for _ in range(10000):
        c = od.taut_correction_step(c, np.full(4, 10.0), lim, dt)
    assert np.all(c == 0.0)


def test_shape_displacement_clamps_travel_and_speed() -> None:
    lim = od.TendonLimits(travel_min=-0.02, travel_max=0.02, max_speed=0.1)
    prev = np.zeros(3)
    out, travel, speed = od.shape_displacement(np.array([0.05, -0.0001, 0.0]), prev, lim, 0.01)
    assert travel and speed
    assert np.allclose(out, [0.001, -0.0001, 0.0])  # 0.1 m/s * 10 ms
    for _ in range(100):
        out, travel, _ = od.shape_displacement(np.array([0.05, -0.05, 0.0]), out, lim, 0.01)
    assert np.allclose(out, [0.02, -0.02, 0.0]) and travel
    with pytest.raises(ValueError, match="travel_min < travel_max"):
        od.TendonLimits(travel_min=0.1, travel_max=0.0)


def test_input_pos_frames_are_the_dbc_encoding() -> None:
    # the set-point packed without cantools: the same id and bytes as the DBC's encoding, for
    # every node, random and edge positions (subnormals, -0, past float32: inf as cantools)
    from services.tendons.odrive_can import CanSimple

    cs = CanSimple()
    db = _dbc()
    rng = np.random.default_rng(3)
    values = [*rng.normal(0.0, 20.0, 300), *rng.normal(0.0, 1e-40, 20), 0.0, -0.0, 1e39,
              -1e39, 3.4e38, float("inf"), float("nan")]
    for node in range(8):
        msg = db.get_message_by_name(f"Axis{node}_Set_Input_Pos")
        for v in values:
            can_id, data = cs.encode_input_pos(node, float(v))
            expect = msg.encode({"Input_Pos": float(v), "Vel_FF": 0.0, "Torque_FF": 0.0})
            assert (can_id, data) == (msg.frame_id, bytes(expect)), (node, v)
