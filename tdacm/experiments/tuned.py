"""The tuned gains, re-exported: they live in :mod:`tdacm.control.tuned` (the controller service
uses them, and production code imports nothing from the experiments)."""

from tdacm.control.tuned import TUNED_GAINS, TUNING_BUDGET, TUNING_SEED

__all__ = ["TUNED_GAINS", "TUNING_BUDGET", "TUNING_SEED"]
