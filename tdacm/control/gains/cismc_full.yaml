# Gains of cismc set by hand for the full plant (docs/full_dynamics.md).
# Loaded by the controller service (gains_preset tuned, or gains_file); docs/control.md.
law: cismc
plant: full
k_e_hat: 600.0
gains:
  k_i: 0.1
  k_sigma: 1.5
  eta: 0.01
  k_if: 7.5
  k_sigmaf: 16.0
  eta_f: 0.4
provenance:
  origin: hand-set
  source: docs/full_dynamics.md
  commit: 19001f3422be8fbd12ebfadc0082553b3ee9826d
  author: Tdacm maintainers
  date: '2026-12-22'
  notes: 'force loop: I = k_if (k_sigmaf + eta_f/phi_f) is at most P^2/4, hence k_e_hat 600 N/m; vision:
    k_i 0.1, k_sigma 1.5 (the defaults k_i 0.5, k_sigma 1 settled ||e_s|| to 0.024 only, in the last
    2 s before 17 s); moved from tdacm.control.gains.FULL_GAINS (issue 19), the same numbers'
