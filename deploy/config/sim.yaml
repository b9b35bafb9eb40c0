# Settings of the sim service in deploy/sim.yaml (tdacm run sim --print-settings lists them all).
preset: seed          # the paper's simulation rod (tdacm/model/presets/seed.yaml)
physics_hz: 1000.0
pacing: realtime
real_time_factor: 1.0
rates:
  clock: 100.0        # nothing in this stack runs lock-step; 1 kHz clock would only load the bus
