"""How stiff must the UAV's holds be for the paper's 2.5 N inside the envelope (issue 16's
stretch goal)? The experiment rod's chain limit (quadratic basis) with the attitude, yaw and
velocity bandwidths of the inner loop scaled; prints one JSON line per row
(docs/full_dynamics/stretch_envelope.log, about 20 s of CPU each):

    .venv/bin/python docs/full_dynamics/stretch_envelope.py
"""
import json

from tdacm.model.envelope import critical_load
from tdacm.model.params import SimParams

base = SimParams.preset("experiment")
il = base.uav.inner_loop
rows = []
for att, yaw, vel in [(1, 1, 1), (1, 4, 1), (2, 1, 1), (4, 1, 1), (2, 2, 1), (4, 4, 1), (4, 4, 2), (8, 8, 2)]:
    p = base.updated(uav={"inner_loop": {**il.model_dump(), "att_bandwidth": il.att_bandwidth * att,
                                         "yaw_bandwidth": il.yaw_bandwidth * yaw,
                                         "vel_bandwidth": il.vel_bandwidth * vel}})
    for part in ("chain",):
        r = critical_load(p, part, basis="quadratic", null_modes=False)
        rows.append({"att_x": att, "yaw_x": yaw, "vel_x": vel, "chain_N": round(r.f_cr, 3), "kind": r.kind})
        print(json.dumps(rows[-1]), flush=True)
