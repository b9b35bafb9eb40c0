"""RDT / netftapi2.xml / READCALINFO codecs, checked against bytes built by hand and independent maths."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from tdacm import se3
from tdacm.devices import ft_filter, netft_cal, rdt
from tdacm.errors import ConfigError, DecodeError

TOL_SI = 1e-12          # relative tolerance of unit conversions
TOL_FILTER = 1e-10      # biquad vs scipy lfilter
INT32 = st.integers(rdt.INT32_MIN, rdt.INT32_MAX)
U32 = st.integers(0, (1 << 32) - 1)


def be32(v: int) -> bytes:
    return (v % (1 << 32)).to_bytes(4, "big")


def test_request_bytes_match_the_manual_layout() -> None:
    assert rdt.pack_request(rdt.RdtCommand.START_REALTIME) == bytes.fromhex("1234000200000000")
    assert rdt.pack_request(rdt.RdtCommand.START_BUFFERED, 10) == bytes.fromhex("123400030000000a")
    assert rdt.pack_request(rdt.RdtCommand.SET_BIAS) == bytes.fromhex("1234004200000000")
    assert rdt.pack_request(rdt.RdtCommand.RESET_LATCH) == bytes.fromhex("1234004100000000")
    assert rdt.pack_request(rdt.RdtCommand.STOP) == bytes.fromhex("1234000000000000")
    req = rdt.unpack_request(bytes.fromhex("12340002000003e8"))
    assert (req.command, req.sample_count) == (2, 1000)


@pytest.mark.parametrize("bad", [b"", bytes(7), bytes(9), bytes.fromhex("4321000200000000")])
def test_bad_requests_raise_decode_error(bad: bytes) -> None:
    with pytest.raises(DecodeError):
        rdt.unpack_request(bad)


@given(U32, U32, U32, st.tuples(INT32, INT32, INT32, INT32, INT32, INT32))
def test_record_layout_is_three_u32_then_six_i32_big_endian(seq: int, ft: int, status: int,
                                                            counts: tuple[int, ...]) -> None:
    rec = rdt.RdtRecord(seq, ft, status, counts)  # type: ignore[arg-type]
    raw = rdt.pack_record(rec)
    by_hand = be32(seq) + be32(ft) + be32(status) + b"".join(
        c.to_bytes(4, "big", signed=True) for c in counts)
    assert raw == by_hand and len(raw) == 36
    assert rdt.unpack_records(raw) == [rec]


def test_buffered_packet_holds_records_back_to_back() -> None:
    recs = [rdt.RdtRecord(i, 7 * i, 0, (i, -i, 2 * i, 0, 1, -1)) for i in range(1, 41)]
    assert rdt.unpack_records(b"".join(rdt.pack_record(r) for r in recs)) == recs


@given(st.binary(max_size=200))
def test_any_bytes_decode_or_raise_decode_error(data: bytes) -> None:
    try:
        recs = rdt.unpack_records(data)
    except DecodeError:
        assert len(data) % 36 or not data
    else:
        assert len(recs) * 36 == len(data)


def test_sequence_step_wraps_around() -> None:
    S = rdt.SeqKind
    assert rdt.sequence_step(1, 2) == rdt.SeqStep(S.NEXT)
    assert rdt.sequence_step(0xFFFFFFFF, 0) == rdt.SeqStep(S.NEXT)
    assert rdt.sequence_step(0xFFFFFFFE, 2) == rdt.SeqStep(S.GAP, 3)
    assert rdt.sequence_step(10, 15) == rdt.SeqStep(S.GAP, 4)
    assert rdt.sequence_step(7, 7).kind is S.DUPLICATE
    assert rdt.sequence_step(7, 6).kind is S.BACKWARD


def test_status_word_classification_and_names() -> None:
    assert rdt.classify_status(0) is rdt.StatusSeverity.OK
    assert rdt.classify_status(0x80010000) is rdt.StatusSeverity.WARN
    assert rdt.classify_status(0x80020000) is rdt.StatusSeverity.ERROR
    assert rdt.classify_status(0x00010000) is rdt.StatusSeverity.ERROR
    assert rdt.decode_status(0) == ()
    assert rdt.decode_status(0x80020000) == ("error summary", "transducer saturation or A/D error")
    assert rdt.decode_status(0x1) == ("bit 0",)
    assert len(rdt.STATUS_BITS) == 30


def test_counts_to_si_for_every_unit_against_independent_constants() -> None:
    lbf = 0.45359237 * 9.80665                      # avoirdupois pound x standard gravity
    force = {"lbf": lbf, "N": 1.0, "klbf": 1e3 * lbf, "kN": 1e3, "kgf": 9.80665, "gf": 9.80665e-3}
    torque = {"lbf-in": lbf * 0.0254, "lbf-ft": lbf * 12 * 0.0254, "N-m": 1.0, "N-mm": 1e-3,
              "kgf-cm": 9.80665e-2, "kN-m": 1e3}
    counts = (1_000_000, -2_000_000, 3, 4_000, -5_000, 6)
    for fu, f_si in force.items():
        for tu, t_si in torque.items():
            cal = netft_cal.Calibration(1e6, 1e3, fu, tu)
            F = netft_cal.counts_to_wrench(cal, counts)
            expect = np.array([4.0 * t_si, -5.0 * t_si, 6e-3 * t_si, f_si, -2 * f_si, 3e-6 * f_si])
            np.testing.assert_allclose(F, expect, rtol=TOL_SI)


@given(st.lists(st.floats(-50, 50), min_size=6, max_size=6))
def test_wrench_to_counts_inverts_within_half_a_count(w: list[float]) -> None:
    cal = netft_cal.Calibration(1_000_000, 1_000, "N", "Nmm")
    back = netft_cal.counts_to_wrench(cal, netft_cal.wrench_to_counts(cal, np.array(w)))
    half = np.array([cal.newton_metre_per_count] * 3 + [cal.newton_per_count] * 3) / 2
    assert np.all(np.abs(back - np.array(w)) <= half * (1 + 1e-9))


@given(st.lists(st.floats(-1e4, 1e4), min_size=6, max_size=6), st.sampled_from([1, 2, 4]))
def test_wrench_to_counts_rounds_half_to_even_and_clips_as_numpy(w: list[float], k: int) -> None:
    # half counts exactly (k=2), ties of either parity, and values past int32 (clipped)
    cal = netft_cal.Calibration(1_000_000, 1_000, "N", "N-m")
    F = np.round(np.array(w) * k) / k
    F[3:] *= 1e-3        # forces in N: up to 1e7 counts, and some past int32 below
    F[5] = F[5] * 1e6
    raw = np.concatenate((F[3:] / cal.newton_per_count, F[:3] / cal.newton_metre_per_count))
    expect = np.clip(np.rint(raw), rdt.INT32_MIN, rdt.INT32_MAX).astype(np.int64)
    got = netft_cal.wrench_to_counts(cal, F)
    assert all(type(c) is int for c in got)
    assert list(got) == expect.tolist()


def test_wrench_to_counts_ties_go_to_even() -> None:
    cal = netft_cal.Calibration(1, 1, "N", "N-m")
    assert netft_cal.wrench_to_counts(cal, np.array([0.5, 1.5, -0.5, 2.5, -1.5, 3.5])) == \
        (2, -2, 4, 0, 2, -0)


def test_non_finite_wrench_to_counts_raises() -> None:
    cal = netft_cal.Calibration(1, 1, "N", "N-m")
    with pytest.raises(ConfigError, match="finite"):
        netft_cal.wrench_to_counts(cal, np.array([0, 0, 0, 0, 0, math.nan]))


@given(st.tuples(INT32, INT32, INT32, INT32, INT32, INT32))
def test_counts_to_wrench_tuple_is_the_same_doubles(counts: tuple[int, ...]) -> None:
    cal = netft_cal.Calibration(3.7, 11.3, "lbf", "lbf-in")
    c = np.array(counts, dtype=np.float64)
    expect = np.concatenate((c[3:] * cal.newton_metre_per_count, c[:3] * cal.newton_per_count))
    got = netft_cal.counts_to_wrench_tuple(cal, counts)
    assert np.array_equal(np.array(got), expect)            # bit for bit, not within a tolerance
    assert np.array_equal(netft_cal.counts_to_wrench(cal, counts), expect)
    with pytest.raises(DecodeError):
        netft_cal.counts_to_wrench_tuple(cal, counts[:5])


LIVE_XML = """<?xml version="1.0"?><netft>
<runstat>0x00000000</runstat><runrate>7000</runrate>
<cfgnam>empty</cfgnam><cfgcalsel>0</cfgcalsel><cfgcalsn>FT12345</cfgcalsn>
<scfgfu>N</scfgfu><scfgtu>Nmm</scfgtu>
<cfgtfx>0;0;0;0;0;0</cfgtfx><scfgtdu>mm</scfgtdu><scfgtau>degrees</scfgtau>
<cfgcpf>1000000</cfgcpf><cfgcpt>1000</cfgcpt><cfgmr>25;25;35;250;250;250</cfgmr>
<setuserfilter>0</setuserfilter><comrdte>Enabled</comrdte><comrdtrate>1000</comrdtrate>
<comrdtbsiz>1</comrdtbsiz><prodname>Net F/T</prodname></netft>"""


def test_netftapi2_fields_of_a_device_page() -> None:
    cfg = netft_cal.parse_netftapi2(LIVE_XML)
    assert cfg.calibration == netft_cal.Calibration(1e6, 1e3, "N", "N-mm")
    assert (cfg.rdt_rate_hz, cfg.buffer_records, cfg.status, cfg.serial) == (1000, 1, 0, "FT12345")
    assert cfg.extra["cfgmr"] == "25;25;35;250;250;250"
    again = netft_cal.parse_netftapi2(netft_cal.build_netftapi2(cfg))
    assert again.calibration == cfg.calibration and again.rdt_rate_hz == 1000


@pytest.mark.parametrize("bad", [
    "", "<netft>", "<other><cfgcpf>1</cfgcpf></other>",
    LIVE_XML.replace("<cfgcpf>1000000</cfgcpf>", ""),
    LIVE_XML.replace("1000000", "-3"), LIVE_XML.replace("1000000", "nan"),
    LIVE_XML.replace("<scfgfu>N</scfgfu>", "<scfgfu>furlong</scfgfu>"),
    LIVE_XML.replace("<cfgcpt>1000</cfgcpt>", "<cfgcpt>1000</cfgcpt><cfgcpt>1</cfgcpt>"),
    '<!DOCTYPE x [<!ENTITY a "b">]><netft/>',
])
def test_malformed_pages_raise_decode_error(bad: str) -> None:
    with pytest.raises(DecodeError):
        netft_cal.parse_netftapi2(bad)


@settings(max_examples=60)
@given(st.text(max_size=300))
def test_any_text_parses_or_raises_decode_error(text: str) -> None:
    with contextlib.suppress(DecodeError):
        netft_cal.parse_netftapi2(text)


def test_readcalinfo_layout() -> None:
    req = netft_cal.pack_calinfo_request()
    assert len(req) == 20 and req[0] == 1 and not any(req[1:])
    cal = netft_cal.Calibration(1_000_000, 1_000, "N", "N-mm")
    raw = netft_cal.pack_calinfo_response(cal, (1, 2, 3, 4, 5, 6))
    by_hand = (bytes.fromhex("1234") + bytes([2, 4]) + (1_000_000).to_bytes(4, "big")
               + (1_000).to_bytes(4, "big") + b"".join(i.to_bytes(2, "big") for i in range(1, 7)))
    assert raw == by_hand and len(raw) == 24
    assert netft_cal.unpack_calinfo_response(raw) == (cal, (1, 2, 3, 4, 5, 6))
    with pytest.raises(DecodeError):
        netft_cal.unpack_calinfo_response(raw[:-1])
    with pytest.raises(DecodeError):
        netft_cal.unpack_calinfo_response(raw[:2] + bytes([9]) + raw[3:])


def test_tip_wrench_is_the_coadjoint_of_T_tip_ft() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        T = se3.exp_se3(rng.normal(size=6))
        R, p = T[:3, :3], T[:3, 3]
        F_ft = rng.normal(size=6)
        f_tip = R @ F_ft[3:]
        m_tip = R @ F_ft[:3] + np.cross(p, f_tip)   # moment transported to the tip origin
        got = ft_filter.wrench_ft_to_tip(se3.coAd(T), F_ft)
        np.testing.assert_allclose(got, np.concatenate((m_tip, f_tip)), atol=1e-12)


def test_butterworth_matches_scipy() -> None:
    fs, fc = 1000.0, 50.0
    f = ft_filter.butterworth_lowpass(fc, fs)
    b, a = signal.butter(2, fc / (fs / 2))
    np.testing.assert_allclose(f.b, b, rtol=TOL_FILTER)
    np.testing.assert_allclose((1.0, *f.a), a, rtol=TOL_FILTER)
    x = np.random.default_rng(0).normal(size=(300, 6))
    state = np.zeros((2, 6))
    ys = []
    for xi in x:
        state, y = ft_filter.biquad_step(f, state, xi)
        ys.append(y)
    np.testing.assert_allclose(np.array(ys), signal.lfilter(b, a, x, axis=0), atol=TOL_FILTER)
    gain = abs(np.polyval(f.b[::-1], np.exp(-1j * 2 * math.pi * fc / fs)) /
               np.polyval((1.0, *f.a)[::-1], np.exp(-1j * 2 * math.pi * fc / fs)))
    assert abs(gain - 1 / math.sqrt(2)) < 1e-9
    x0 = np.arange(6.0)
    s0 = ft_filter.biquad_initial_state(f, x0)
    _, y = ft_filter.biquad_step(f, s0, x0)
    np.testing.assert_allclose(y, x0, atol=1e-12)
