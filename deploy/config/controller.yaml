# Settings of the controller service in deploy/sim.yaml.
law: proposed         # CFTSMC + RBFNN (pd_pi and cismc are the baselines)
projection: true      # vision task projected off the force direction (docs/control.md)
model_preset: seed_probe   # the same model and probe as the sim
auto_start: true      # in simulation the task starts at once; on hardware the operator starts it
# input timeouts relaxed for the shared-CPU simulated stack, as deploy/config/safety.yaml
lines_timeout_s: 1.0
wrench_timeout_s: 0.2
state_timeout_s: 0.5
