# Gains of pd_pi tuned on the ideal plant, written by `tdacm experiment tune --budget 60 --seed 0 --install`.
# Loaded by the controller service (gains_preset tuned, or gains_file); docs/control.md.
law: pd_pi
plant: ideal
gains:
  K_p: 6.605465276350668
  K_d: 0.13927459771533798
  K_pf: 16.48063450000681
  K_if: 34.094329016851574
provenance:
  command: tdacm experiment tune --budget 60 --seed 0 --install
  date: '2026-12-15'
  commit: c37dc0509c94cdfc7098666c1d7ddf7f45f71ab3
  procedure: 'hand-set gains, 30 log-uniform samples, a (1+1)-ES in log space (the procedure before
    Optuna: docs/control.md 6.2)'
  budget: 60
  seed: 0
  trials: 60
  best_cost: 7.215880117323998
  default_cost: 14.29809144823578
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
