"""MCAP log of an in-process experiment: ``controller/status``, ``controller/reference`` and
``sim/truth`` (decimated),
protobuf-encoded with embedded schemas, so the run opens in Foxglove/Rerun like a bus log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_protobuf.writer import Writer

from schemas import codec, sim_pb2
from tdacm.experiments.runner import Trace


def write_trace(path: Path, traces: dict[str, Trace], law: str, robot: str = "exp",
                decimate: int = 10) -> Path:
    """One file with each trace under ``tdacm/<robot>/<label>/...`` every ``decimate`` steps."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        w = Writer(fh)
        for label, tr in traces.items():
            base = f"tdacm/{robot}/{label}"
            for seq, k in enumerate(range(0, tr.t.size, decimate)):
                stamp = round(float(tr.t[k]) * 1e9)
                e = tr.E_s[k]
                st = codec.controller_status(
                    stamp, e[np.isfinite(e)], (), tr.V_cmd[k],
                    mode="contact" if tr.f_n[k] > 0.0 else "free_flight", law=law,
                    e_f=float(tr.e_f[k]), f_n=float(tr.f_n_meas[k]),
                    delta_f_hat=float(tr.Delta_hat_f[k]), damped_pinv=bool(tr.damped[k]),
                    n_lines=int(tr.n_lines[k]), trigger="wrench")
                st.header.seq = seq  # a log written here: no publisher numbers it
                w.write_message(f"{base}/controller/status", st, log_time=stamp,
                                publish_time=stamp, sequence=seq)
                tru = sim_pb2.SimTruth()
                tru.header.stamp_ns, tru.header.seq, tru.header.frame_id = stamp, seq, "world"
                codec.encode_vector3(tru.camera.position, tr.p_cam[k])
                tru.contact_depth = float(max(tr.pen[k], 0.0))
                tru.normal_force = float(tr.f_n[k])
                tru.step = k
                w.write_message(f"{base}/sim/truth", tru, log_time=stamp, publish_time=stamp,
                                sequence=seq)
                rf = codec.reference(stamp, tr.s_d[k], (), float(tr.f_dn[k]), 0.0)
                rf.header.seq = seq
                w.write_message(f"{base}/controller/reference", rf, log_time=stamp,
                                publish_time=stamp, sequence=seq)
        w.finish()
    return path
