# Gains of proposed tuned on the ideal plant, written by `tdacm experiment tune --budget 60 --seed 0 --install`.
# Loaded by the controller service (gains_preset tuned, or gains_file); docs/control.md.
law: proposed
plant: ideal
gains:
  C1_s: 0.5162980107777554
  C2_s: 0.1468199402882138
  k_s: 0.02335004289069805
  C1_f: 0.17956580651916537
  C2_f: 29.937795304610294
  k_f: 0.0026433934671167155
  Gamma_s: 1.0000000000000004e-06
  Gamma_f: 4.620316962996907
provenance:
  command: tdacm experiment tune --budget 60 --seed 0 --install
  date: '2026-12-15'
  commit: c37dc0509c94cdfc7098666c1d7ddf7f45f71ab3
  procedure: 'hand-set gains, 30 log-uniform samples, a (1+1)-ES in log space (the procedure before
    Optuna: docs/control.md 6.2)'
  budget: 60
  seed: 0
  trials: 60
  best_cost: 21.6160281109845
  default_cost: 1006.6644451849384
  projection: false
  scenario:
    name: tune
    reference: tune
    duration_s: 3.0
    p0_offset:
    - -0.012
    - -0.0008
    - 0.01
    rotvec0:
    - -0.02
    - 0.04
    - -0.06
    feature_rate_hz: 30.0
    feature_latency_s: 0.02
    actuator_tau_s: 0.02
    command_delay_s: 0.01
    force_noise_N: 0.005
  notes: moved from tdacm/control/tuned.py and services/experiments/tuned_gains.json (issue 19); the
    same numbers
