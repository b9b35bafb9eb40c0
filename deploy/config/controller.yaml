# Settings of the controller service in deploy/sim.yaml.
law: proposed         # CFTSMC + RBFNN (pd_pi and cismc are the baselines)
projection: true      # vision task projected off the force direction (docs/control.md)
model_preset: seed_probe   # the same model and probe as the sim
auto_start: true      # in simulation the task starts at once; on hardware the operator starts it
# input timeouts relaxed for the shared-CPU simulated stack, as deploy/config/safety.yaml
lines_timeout_s: 1.0
wrench_timeout_s: 0.2
state_timeout_s: 0.5
# no servoing on an image that stopped coming: 30 Hz features ~40 ms late are at most ~75 ms
# old at a loop step; past 150 ms the vision feedback holds and the force loop goes on
vision_hold_s: 0.15
