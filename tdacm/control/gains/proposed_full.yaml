# Gains of proposed set by hand for the full plant (docs/full_dynamics.md).
# Loaded by the controller service (gains_preset tuned, or gains_file); docs/control.md.
law: proposed
plant: full
k_e_hat: 40.0
gains:
  C1_s: 0.5162980107777554
  C2_s: 0.1468199402882138
  k_s: 0.02335004289069805
  Gamma_s: 1.0e-06
  C1_f: 0.3
  C2_f: 0.05
  k_f: 0.0
  Gamma_f: 8.0
provenance:
  origin: hand-set
  source: docs/full_dynamics.md
  commit: 19001f3422be8fbd12ebfadc0082553b3ee9826d
  author: Tdacm maintainers
  date: '2026-12-22'
  notes: 'force loop: the shaper Theta(e_f) carries a unit proportional term (J = 1), hence k_e_hat
    40 N/m for the same loop as PD/PI''s (C1_f, C2_f, Gamma_f by hand, k_f 0); vision: the ideal plant''s
    tuned C1_s, C2_s, k_s and Gamma_s (proposed_ideal.yaml, rounded Gamma_s); moved from tdacm.control.gains.FULL_GAINS
    (issue 19), the same numbers'
