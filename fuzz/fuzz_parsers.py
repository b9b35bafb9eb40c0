"""Coverage-guided fuzz target (atheris, libFuzzer) over every tdacm decoder and device parser.

One input = one selector byte + payload. Targets: the runtime decode of every bus message type,
ATI RDT records / requests / READCALINFO / netftapi2.xml, Vicon UDP frames, ODrive CAN Simple
frames, the socketcand ``send`` parser, and MAVLink as ``mavutil`` parses it. A documented
exception (see tests/fuzz/test_fuzz_decoders.py) is fine; anything else is a crash that
libFuzzer saves as ``crash-<sha1>`` for a regression test.

    pip install atheris                      # 3.0.0 has CPython 3.11 wheels
    python fuzz/fuzz_parsers.py -max_total_time=3600 -rss_limit_mb=2048 fuzz/corpus
    python fuzz/fuzz_parsers.py crash-<sha1>  # replay one input
    TDACM_FUZZ_SKIP=3 python fuzz/fuzz_parsers.py ...  # skip targets by selector (known crash)

Selectors: 0 runtime decode, 1 RDT records, 2 RDT request/READCALINFO, 3 netftapi2.xml,
4 Vicon, 5 CAN Simple, 6 socketcand send, 7 MAVLink. Crashes found so far are kept in
``fuzz/regressions/`` and replayed by tests/fuzz/test_fuzz_regressions.py.

Seeds: ``python fuzz/fuzz_parsers.py --write-seeds fuzz/corpus`` writes one valid encoding per
target into the corpus folder first (the fuzzer then mutates from real messages).
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere: repo imports

with atheris.instrument_imports():
    from pymavlink.dialects.v20 import common as mav

    from schemas.registry import HEALTH_TYPE, TOPIC_TYPES
    from services.runtime.bus import ENCODING_PREFIX, decode, nonfinite_field
    from services.tendons import hub
    from services.tendons.odrive_can import CanSimple
    from tdacm.devices import netft_cal, rdt, vicon
    from tdacm.errors import DecodeError

TYPES = list(dict.fromkeys([*TOPIC_TYPES.values(), HEALTH_TYPE]))
CAN = CanSimple()
CAL = netft_cal.Calibration(1_000_000, 1_000, "N", "N-mm")
N_TARGETS = 8


SKIP = {int(x) for x in os.environ.get("TDACM_FUZZ_SKIP", "").split(",") if x.strip()}


def one_input(data: bytes) -> None:
    if not data:
        return
    sel, payload = data[0] % N_TARGETS, data[1:]
    if sel in SKIP:
        return
    if sel == 0:
        t = TYPES[payload[0] % len(TYPES)] if payload else TYPES[0]
        with contextlib.suppress(DecodeError):
            nonfinite_field(decode(t, payload[1:], ENCODING_PREFIX + t.DESCRIPTOR.full_name))
    elif sel == 1:
        with contextlib.suppress(DecodeError):
            for r in rdt.unpack_records(payload):
                netft_cal.counts_to_wrench(CAL, r.counts)
                rdt.decode_status(r.status)
    elif sel == 2:
        for fn in (rdt.unpack_request, netft_cal.unpack_calinfo_response):
            with contextlib.suppress(DecodeError):
                fn(payload)
    elif sel == 3:
        with contextlib.suppress(DecodeError):
            netft_cal.parse_netftapi2(payload)
    elif sel == 4:
        with contextlib.suppress(DecodeError):
            for obj in vicon.unpack_frame(payload).objects:
                vicon.object_to_T(obj)
    elif sel == 5:
        can_id = int.from_bytes(payload[:4].ljust(4, b"\0"), "little") & 0x1FFFFFFF
        with contextlib.suppress(DecodeError):
            CAN.decode(can_id if payload[:1] != b"\0" else can_id & 0x7FF, payload[4:])
    elif sel == 6:
        with contextlib.suppress(ValueError):
            hub.parse_send(payload.decode("latin-1"))
    else:
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        with contextlib.suppress(mav.MAVError):
            for m in parser.parse_buffer(payload) or []:
                m.to_dict()


def write_seeds(folder: Path) -> None:
    from tests.fuzz.test_fuzz_decoders import MAV, RDT_RECORD, VICON, XML, sample_message

    folder.mkdir(parents=True, exist_ok=True)
    seeds = {f"runtime-{i}": bytes([0, i]) + sample_message(t) for i, t in enumerate(TYPES)}
    seeds |= {"rdt": b"\1" + RDT_RECORD * 2, "req": b"\2" + rdt.pack_request(2),
              "xml": b"\3" + XML, "vicon": b"\4" + VICON,
              "can": b"\5" + (0x009).to_bytes(4, "little") + bytes(8),
              "socketcand": b"\6send 009 2 01 02", "mavlink": b"\7" + MAV}
    for name, blob in seeds.items():
        (folder / f"seed-{name}").write_bytes(blob)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--write-seeds":
        write_seeds(Path(sys.argv[2]))
        sys.exit(0)
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
