"""The codec on the 1 kHz topics, as ratios to the raw protobuf path measured in the same run.

Each case is timed as the median over ``--repeat`` batches of ``--n`` calls (per call, us, in
the thread's CPU time, ``time.thread_time``), and reported with the ratio of that median to its
baseline's median (1.0: the codec costs what hand-written protobuf code costs). Prints one JSON
object. Cases (baseline in brackets):

- ``wrench_decode_vector``: bytes -> ``ParseFromString`` -> ``codec.decode_wrench_vector``,
  what the controller and safety do on every ``force/wrench`` [``wrench_decode_raw``: the same
  parse, then ``np.array`` of the six fields read by hand, as the services did before the
  codec; no finiteness check];
- ``wrench_decode_typed``: the same through ``codec.decode_wrench(...).as_vector()``, the
  named-parts :class:`tdacm.spatial.Wrench` on the way [``wrench_decode_raw``];
- ``wrench_encode``: a (6,) array -> ``codec.wrench_stamped(Wrench.from_vector(F))`` ->
  ``SerializeToString`` (the force service and the sim) [``wrench_encode_raw``: header and six
  fields set by hand];
- ``vehicle_cmd_encode`` / ``arm_cmd_encode``: the controller's commands
  (``codec.vehicle_command``, ``codec.arm_command`` of 4 strain rates) -> bytes
  [``*_raw``: set by hand].

Every codec case is checked to give the same bytes / the same float64 values as its baseline
before it is timed (bit-identical, or the benchmark exits 1). No threshold is asserted here:
the figure is for the README and the issue, on whatever machine runs it.

``python benchmarks/codec.py [--n 2000] [--repeat 15]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from schemas import arm_pb2, codec, force_pb2, vehicle_pb2

F6 = np.array([0.012, -0.034, 0.0051, 0.25, -0.5, -2.5])
V3 = np.array([0.1, -0.02, 0.003])
Q4 = np.array([0.01, -0.02, 0.03, 0.04])
T_NS = 1_234_567_890_123


def wrench_encode_raw() -> bytes:
    m = force_pb2.WrenchStamped(device_seq=7)
    m.header.stamp_ns, m.header.frame_id = T_NS, "ft"
    w = m.wrench
    w.angular.x, w.angular.y, w.angular.z = float(F6[0]), float(F6[1]), float(F6[2])
    w.linear.x, w.linear.y, w.linear.z = float(F6[3]), float(F6[4]), float(F6[5])
    return m.SerializeToString()


def wrench_encode() -> bytes:
    return codec.wrench_stamped(T_NS, codec.Wrench.from_vector(F6), "ft",
                                device_seq=7).SerializeToString()


WIRE = wrench_encode_raw()


def wrench_decode_raw() -> np.ndarray:
    m = force_pb2.WrenchStamped()
    m.ParseFromString(WIRE)
    w = m.wrench
    return np.array([w.angular.x, w.angular.y, w.angular.z, w.linear.x, w.linear.y, w.linear.z])


def wrench_decode_vector() -> np.ndarray:
    m = force_pb2.WrenchStamped()
    m.ParseFromString(WIRE)
    return codec.decode_wrench_vector(m.wrench)


def wrench_decode_typed() -> np.ndarray:
    m = force_pb2.WrenchStamped()
    m.ParseFromString(WIRE)
    return codec.decode_wrench(m.wrench).as_vector()


def vehicle_cmd_encode_raw() -> bytes:
    m = vehicle_pb2.VehicleCommand(yaw_rate=0.05, hold=False, frame=vehicle_pb2.VehicleCommand.WORLD)
    m.header.stamp_ns, m.header.frame_id = T_NS, "world"
    m.velocity.x, m.velocity.y, m.velocity.z = float(V3[0]), float(V3[1]), float(V3[2])
    return m.SerializeToString()


def vehicle_cmd_encode() -> bytes:
    return codec.vehicle_command(T_NS, V3, 0.05).SerializeToString()


def arm_cmd_encode_raw() -> bytes:
    m = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE)
    m.header.stamp_ns, m.header.frame_id = T_NS, "arm_base"
    m.values.extend(float(v) for v in Q4)
    return m.SerializeToString()


def arm_cmd_encode() -> bytes:
    return codec.arm_command(T_NS, arm_pb2.ArmCommand.STRAIN_RATE, Q4).SerializeToString()


CASES: dict[str, tuple[Callable[[], Any], Callable[[], Any]]] = {
    "wrench_decode_vector": (wrench_decode_vector, wrench_decode_raw),
    "wrench_decode_typed": (wrench_decode_typed, wrench_decode_raw),
    "wrench_encode": (wrench_encode, wrench_encode_raw),
    "vehicle_cmd_encode": (vehicle_cmd_encode, vehicle_cmd_encode_raw),
    "arm_cmd_encode": (arm_cmd_encode, arm_cmd_encode_raw),
}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bytes):
        return a == b
    return a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _median_us(f: Callable[[], Any], n: int, repeat: int) -> float:
    # the thread's CPU time: on a shared machine the wall clock carries the others' load
    return statistics.median(timeit.repeat(f, timer=time.thread_time, number=n,
                                           repeat=repeat)) / n * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="calls per batch")
    ap.add_argument("--repeat", type=int, default=15, help="batches per case")
    a = ap.parse_args()
    for name, (f, base) in CASES.items():
        if not _same(f(), base()):
            print(f"{name}: not bit-identical to its baseline", file=sys.stderr)
            return 1
    out: dict[str, Any] = {"n": a.n, "repeat": a.repeat, "bit_identical": True}
    for name, (f, base) in CASES.items():
        # each case beside its own baseline, measured just before it: a change of load on a
        # shared machine moves both
        t_base = _median_us(base, a.n, a.repeat)
        t = _median_us(f, a.n, a.repeat)
        out[name] = {"median_us": round(t, 3), "baseline": base.__name__,
                     "baseline_median_us": round(t_base, 3), "ratio": round(t / t_base, 3)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
