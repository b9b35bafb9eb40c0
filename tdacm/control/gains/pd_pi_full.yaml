# Gains of pd_pi set by hand for the full plant (docs/full_dynamics.md).
# Loaded by the controller service (gains_preset tuned, or gains_file); docs/control.md.
law: pd_pi
plant: full
k_e_hat: 10.0
gains:
  K_p: 1.0
  K_d: 0.0
  K_pf: 0.3
  K_if: 2.8
provenance:
  origin: hand-set
  source: docs/full_dynamics.md
  commit: 19001f3422be8fbd12ebfadc0082553b3ee9826d
  author: Tdacm maintainers
  date: '2026-12-22'
  notes: 'force loop: a PI on e_f over the UAV''s velocity PI (k_v 3 1/s, k_i 1 1/s^2, m_est 2.36
    kg): K_pf/k_e_hat 0.03 m/s/N keeps the direct push m_est k_v K_pf/k_e_hat near 0.2 (more chatters),
    K_if/k_e_hat 0.28 m/s^2/N puts the slow pair at -0.42 and -1.7 1/s (f_n within 5 % after about
    3 s); vision: K_p 1, no derivative; moved from tdacm.control.gains.FULL_GAINS (issue 19), the
    same numbers'
