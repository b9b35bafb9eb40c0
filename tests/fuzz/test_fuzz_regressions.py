"""Replays of the crashes the atheris target (fuzz/fuzz_parsers.py) found, kept in fuzz/regressions.

``netftapi2-utf7-declaration``: an XML declaration naming a multi-byte codec (``utf-7``) makes
``xml.etree`` raise ``ValueError`` (an unknown codec name: ``LookupError``, found by hypothesis);
``tdacm.devices.netft_cal.parse_netftapi2`` must turn both into its documented ``DecodeError``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tdacm.devices import netft_cal
from tdacm.errors import DecodeError

REGRESSIONS = Path(__file__).resolve().parents[2] / "fuzz" / "regressions"


def test_netftapi2_multibyte_declaration_is_a_decode_error() -> None:
    data = (REGRESSIONS / "netftapi2-utf7-declaration").read_bytes()[1:]  # drop the selector
    with pytest.raises(DecodeError):
        netft_cal.parse_netftapi2(data)


def test_netftapi2_unknown_codec_is_a_decode_error() -> None:
    with pytest.raises(DecodeError):
        netft_cal.parse_netftapi2(b'<?xml version="1.0" encoding="no-such-codec"?><netft></netft>')
