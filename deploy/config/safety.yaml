# The safety supervisor in deploy/sim.yaml. The simulated stack shares a small machine among eight
# processes, where scheduling stalls of tens of milliseconds are normal; on the aircraft the
# defaults hold (lines 200 ms, wrench 20 ms, vehicle state 100 ms): see deploy/aircraft.yaml.
lines_timeout_s: 1.0
wrench_timeout_s: 0.2
vehicle_timeout_s: 0.5
model_preset: seed_probe          # the sim's tool: contact force along the probe
required_services: [sim, vision, controller]
