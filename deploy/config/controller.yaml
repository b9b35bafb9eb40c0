# Settings of the controller service in deploy/sim.yaml.
law: proposed         # CFTSMC + RBFNN (pd_pi and cismc are the baselines)
projection: true      # vision task projected off the force direction (docs/control.md)
model_preset: seed_probe   # the same model and probe as the sim
auto_start: true      # in simulation the task starts at once; on hardware the operator starts it
# input timeouts relaxed for the shared-CPU simulated stack, as deploy/config/safety.yaml
lines_timeout_s: 1.0
wrench_timeout_s: 0.2
state_timeout_s: 0.5
# no servoing on an image that stopped coming: on the shared 2-core box the 30 Hz features
# arrive 40 ms late (median; 85 ms at the 90th percentile) and one frame in six is dropped, so
# a step sees lines up to ~150 ms old in normal running (0.15 s held 14 % of the steps of one
# Test 1 run and cost 22 % of vision RMSE); past 300 ms the vision feedback holds and the
# force loop goes on. The aircraft holds past 150 ms (deploy/aircraft.yaml).
vision_hold_s: 0.3
