"""MCAP log of an in-process experiment: ``controller/status``, ``controller/reference`` and
``sim/truth`` (decimated),
protobuf-encoded with embedded schemas, so the run opens in Foxglove/Rerun like a bus log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_protobuf.writer import Writer

from schemas import codec, controller_pb2, sim_pb2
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
                st = controller_pb2.ControllerStatus()
                st.header.stamp_ns, st.header.seq, st.header.frame_id = stamp, seq, "camera"
                st.mode = "contact" if tr.f_n[k] > 0.0 else "free_flight"
                st.law = law
                e = tr.E_s[k]
                st.e_s.extend(float(x) for x in e[np.isfinite(e)])
                st.e_f = float(tr.e_f[k])
                st.f_n = float(tr.f_n_meas[k])
                st.delta_f_hat = float(tr.Delta_hat_f[k])
                st.q_dot_des.extend(float(x) for x in tr.V_cmd[k])
                st.damped_pinv = bool(tr.damped[k])
                st.n_lines = int(tr.n_lines[k])
                st.trigger = "wrench"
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
                rf = controller_pb2.Reference()
                rf.header.stamp_ns, rf.header.seq, rf.header.frame_id = stamp, seq, "camera"
                rf.s_d.extend(float(x) for x in tr.s_d[k])
                rf.line_ids.extend(range(tr.s_d.shape[1] // 2))
                rf.f_dn = float(tr.f_dn[k])
                w.write_message(f"{base}/controller/reference", rf, log_time=stamp,
                                publish_time=stamp, sequence=seq)
        w.finish()
    return path
