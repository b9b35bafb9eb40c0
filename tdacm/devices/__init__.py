"""Pure helpers for the hardware links (device byte layouts, units, frames): no sockets, no
files, no clock. One module per device family, e.g.

- :mod:`tdacm.devices.odrive`: ODrive axis enumerations (as in the CAN Simple DBC), classical
  CAN frame lengths and bus load, spool kinematics and the motor + tendon model that the motor
  emulator integrates.
- :mod:`tdacm.devices.mavlink_frames`: conversions between our frames (``world`` z up, ``uav``
  FLU) and MAVLink's (``LOCAL_NED``, body FRD), PX4 and ArduPilot mode encodings.
- :mod:`tdacm.devices.rdt`, :mod:`tdacm.devices.vicon`: ATI Net F/T RDT and the Vicon
  Tracker UDP object stream.
"""
