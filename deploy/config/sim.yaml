# Settings of the sim service in deploy/sim.yaml (tdacm run sim --print-settings lists them all).
preset: seed_probe    # the paper's simulation rod with the probe of Tests 1-3 (tdacm/model/presets)
physics_hz: 1000.0
pacing: realtime
real_time_factor: 1.0
rates:
  clock: 100.0        # nothing in this stack runs lock-step; 1 kHz clock would only load the bus
initial_position: [0.0, -0.95433, 1.0]  # m: the probe starts 0.75 mm off the wall (Test 1, case 1)
