# Settings of the sim service in deploy/sim.yaml (tdacm run sim --print-settings lists them all).
preset: seed_probe    # the paper's simulation rod with the probe of Tests 1-3 (tdacm/model/presets)
# full (the default): tendon motors, compliant arm (one quadratic strain section, the basis
# left to the dynamics: tdacm.model.params.plant_basis) and the UAV's attitude dynamics, on
# which the controller runs its compliant-plant option and the supervisor its buckling guard;
# kinematic: the paper's simulation model (commanded UAV rates and strain rates realised
# exactly, contact force from the penetration, one constant section). deploy/sim.yaml sets it
# from TDACM_SIM_DYNAMICS; the HIL and fault-test stacks pin kinematic.
dynamics: full
physics_hz: 1000.0
pacing: realtime
# two 1 ms steps per wake-up: on a shared 2-core box a thread woken 1000 times a second pays
# about 13 % of a core more than one woken 500 times (measured, sim alone, 1 kHz F/T); the
# F/T is then two samples per wake, commands are read at every step
steps_per_wake: 2
real_time_factor: 1.0
rates:
  clock: 100.0        # nothing in this stack runs lock-step; 1 kHz clock would only load the bus
  # F/T at the sensor's 1 kHz. It was 500 Hz while the 1 kHz stream's decoding left a 2-core
  # box no headroom (loop delay median 20-35 ms against 10-13 ms); since the codec's wrench
  # decode and the per-wrench kernels (issue 18), a quiet 2-core run at 1 kHz against 500 Hz,
  # back to back (benchmarks/stack_cpu.py): 189 against 190 % CPU, the controller handling
  # 640 against 530 messages a second, wrench to command median 2.3 against 4.3 ms.
  force: 1000.0
# Test 1, case 1 of `tdacm experiment square --plant kinematic` (tdacm/experiments/compliant.py
# places the UAV the same way): camera 2 cm right, 1.5 cm above and 1 mm further from the wall
# than the first desired pose (the probe 0.75 mm off the wall), yaw pi/2 - 0.02 rad; the
# triangle centred 0.985 m higher than there, as the UAV is.
initial_position: [0.0, -0.86433333, 1.0]   # m, world
initial_yaw: 1.5507963267948966             # rad
scene:
  triangle_center: [0.0, 0.985]             # m on the wall (x, z)
# A velocity or strain-rate command is good for 50 ms, then the UAV and the arm hold: a stalled
# controller (a loaded CPU, a pause) must not keep pushing the probe into the wall on its last
# command (the vehicle and tendon services do the same with their cmd_timeout_s).
vehicle_cmd_timeout_s: 0.05
arm_cmd_timeout_s: 0.05
