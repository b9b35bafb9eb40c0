"""Rerun viewer bridge: live from the bus or offline from MCAP logs. Rerun analytics are off
unless the environment says otherwise (``RERUN_ANALYTICS`` is set to 0 before rerun loads)."""

import os

os.environ.setdefault("RERUN_ANALYTICS", "0")
