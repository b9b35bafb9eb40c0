"""Per-message CPU of the onboard services' own hot paths (issue 18 item 2), without the bus.

Each case is the best of ``--repeat`` batches, per message, in the thread's CPU time
(``time.thread_time``: what another process on the box takes does not count). Prints one JSON
object. The bus's own put and subscribe path is the runtime's (``benchmarks/bus_latency.py``);
a whole service under load is ``benchmarks/stack_cpu.py``. Cases:

- ``force_record_us`` (``frame_id`` ft, and ``force_record_tip_us``): one RDT datagram through
  ``ForceService.on_packet``: decode, sequence and status checks, counts to SI, the message
  filled and serialised. The service is set up for real against an in-process Net F/T emulator
  (its calibration over HTTP); only its publisher is one that serialises, since the bus put is
  the runtime's. ``force_sha`` hashes the bytes of all records (the same on any build that
  publishes the same wrenches).
- ``ft_emulator_record_us``: one record of the Net F/T emulator with 5000 counts of noise.
- ``safety_wrench_us``: what the supervisor does per ``force/wrench``: decode, the
  ``SafetySupervisor.on_wrench`` checks, the stuck-at check.
- ``vision_frame_ms`` / ``vision_frame_kept_heap_ms``: one 640x480 JPEG of the paper's target
  (:func:`services.vision.camera_emulator.render_frames`) decoded to BGR, as the HTTP source
  delivers it, then ``LinePipeline.process`` (lsd, first-frame reference), in a child process
  with glibc's default heap and one with ``memory.keep_freed_heap`` (the vision service's);
  ``*_page_faults`` per frame.

``python benchmarks/onboard_hotpaths.py [--n 3000] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import hashlib
import json
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def best_us(fn: Callable[[int], Any], n: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.thread_time()
        for i in range(n):
            fn(i)
        best = min(best, (time.thread_time() - t0) / n * 1e6)
    return best


class _Serialiser:
    """Stands in for the bus publisher: serialises as its put does, keeps the bytes."""

    def __init__(self) -> None:
        self.out: list[bytes] = []

    def put(self, msg: Any) -> int:
        from services.runtime.wire import serialize

        self.out.append(serialize(msg))
        return len(self.out)


def force_cases(n: int, repeat: int) -> dict[str, Any]:
    from services.force.emulator import NetFTEmulator, NetFTEmulatorSettings
    from services.force.service import ForceService, ForceSettings
    from tdacm.devices import rdt

    emu = NetFTEmulator(NetFTEmulatorSettings(noise_counts=5000, torque_unit="N-mm")).start()
    out: dict[str, Any] = {}
    try:
        emu.set_source(lambda _t: np.array([0.001, -0.002, 0.003, 0.1, -0.2, 1.5]))
        packets = [rdt.pack_record(emu._make_record(emu._t0 + i / 1000)) for i in range(n)]
        out["ft_emulator_record_us"] = best_us(
            lambda i: rdt.pack_record(emu._make_record(emu._t0 + i / 1000)), n, repeat)
        for key, frame in (("force_record_us", "ft"), ("force_record_tip_us", "tip")):
            digest = ""
            for _ in range(repeat):
                svc = ForceService(ForceSettings(http_port=emu.ports["http_port"],
                                                 rdt_port=emu.ports["rdt_port"], frame_id=frame))
                pub = _Serialiser()
                svc.publisher = lambda *_a, _p=pub, **_k: _p  # type: ignore[method-assign, assignment]
                old = signal.getsignal(signal.SIGUSR1)
                svc.setup()   # its RDT thread starts only with a bus session: none here
                signal.signal(signal.SIGUSR1, old)
                svc.clock.now_ns = lambda: 1_700_000_000_000_000_000  # type: ignore[method-assign]
                t = best_us(lambda i, s=svc: s.on_packet(packets[i]), n, 1)
                out[key] = min(out.get(key, t), t)
                svc.link.close()
                digest = hashlib.sha256(b"".join(pub.out)).hexdigest()[:16]
            out[key.replace("_us", "_sha")] = digest
    finally:
        emu.close()
    return out


def safety_case(n: int, repeat: int) -> float:
    from schemas import codec, force_pb2
    from services.safety.service import SafetySettings
    from tdacm import guards
    from tdacm import safety as sf

    s = SafetySettings()
    sup = sf.SafetySupervisor(s.params())
    floor = (s.stuck_torque_noise_floor_Nm,) * 3 + (s.stuck_force_noise_floor_N,) * 3
    det = guards.StuckDetector(guards.StuckParams(s.stuck_wrench_exact_samples,
                                                  s.stuck_wrench_window, floor), 6)
    rng = np.random.default_rng(0)
    msgs = []
    for i in range(n):
        F = rng.normal(0.0, 0.005, 6) + np.array([0, 0, 0, -0.5, 0, 1.0])
        m = codec.wrench_stamped(10**9 + i * 10**6, codec.Wrench.from_vector(F), "ft", 0, i)
        msgs.append(force_pb2.WrenchStamped.FromString(m.SerializeToString()))
    seq = iter(range(1, 10**9))

    def one(i: int) -> None:
        m = msgs[i]
        F = codec.decode_wrench_vector(m.wrench, finite=False)
        sup.on_wrench(m.header.stamp_ns, time.monotonic_ns(), F, "")
        det.update(next(seq), F)

    return best_us(one, n, repeat)


VISION_CHILD = r"""
import json, math, resource, sys, time, pathlib
import cv2, numpy as np
cv2.setNumThreads(1)
if sys.argv[1] == "kept":
    from services.runtime import memory
    memory.keep_freed_heap()
from tdacm.camera import CameraIntrinsics
from tdacm.vision.pipeline import LinePipeline
jpgs = [p.read_bytes() for p in sorted(pathlib.Path(sys.argv[3]).glob("*.jpg"))]
dec = lambda j: cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR)
pipe = LinePipeline("lsd", CameraIntrinsics.from_fov(math.radians(60), 640, 480))
pipe.set_reference_image(dec(jpgs[0]))
best = (float("inf"), 0.0)
for _ in range(int(sys.argv[2])):
    f0, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.thread_time()
    for j in jpgs:
        pipe.process(dec(j))
    best = min(best, ((time.thread_time() - t0) / len(jpgs) * 1e3,
                      (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / len(jpgs)))
print(json.dumps(best))
"""


def vision_cases(repeat: int) -> dict[str, float]:
    import itertools
    import tempfile
    from pathlib import Path

    from services.vision.camera_emulator import CameraEmulatorSettings, render_frames

    out: dict[str, float] = {}
    # rendered here, read there: the child's heap is then a vision service's (bytes in,
    # frames decoded and processed), not a renderer's
    tmp = tempfile.TemporaryDirectory(prefix="tdacm-hotpaths-")
    frames = render_frames(CameraEmulatorSettings(jpeg_quality=90))
    for k, jpeg in enumerate(itertools.islice(frames, 30)):
        (Path(tmp.name) / f"{k:03d}.jpg").write_bytes(jpeg)
    for mode, key in (("default", "vision_frame"), ("kept", "vision_frame_kept_heap")):
        r = subprocess.run([sys.executable, "-c", VISION_CHILD, mode, str(repeat), tmp.name],
                           capture_output=True, text=True, timeout=600, check=True)
        ms, faults = json.loads(r.stdout.strip().splitlines()[-1])
        out[f"{key}_ms"], out[f"{key}_page_faults"] = ms, faults
    tmp.cleanup()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--n", type=int, default=3000, help="messages per batch")
    ap.add_argument("--repeat", type=int, default=5, help="batches (best taken)")
    a = ap.parse_args()
    res: dict[str, Any] = {"benchmark": "onboard_hotpaths", "n": a.n, "repeat": a.repeat}
    res.update(force_cases(a.n, a.repeat))
    res["safety_wrench_us"] = safety_case(a.n, a.repeat)
    res.update(vision_cases(max(2, a.repeat // 2)))
    res["maxrss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
