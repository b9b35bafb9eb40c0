"""Bit-identity of the controller core across a performance change: a recorded event stream
(tests/control/core_stream.py) through every law on the camera core and on the model core, the
sha256 of every output field compared with ``data/core_golden.json``.

The digests were recorded from the code before the per-wrench kernels (main at e2c3bbc) on this
x86-64 box with numpy's OpenBLAS; a matrix product's summation order is the BLAS kernel's, so
another CPU family or BLAS may need the file re-recorded from that reference code
(``python -m tests.control.core_stream --write``) before it can judge a change.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.control import core_stream

GOLDEN = json.loads((Path(__file__).parent / "data" / "core_golden.json").read_text())


def test_golden_covers_every_configuration() -> None:
    assert sorted(GOLDEN) == sorted(core_stream.configurations())


@pytest.mark.parametrize("name", core_stream.configurations())
def test_core_outputs_bit_identical(name: str) -> None:
    digest, n = core_stream.digest(name)
    assert n == GOLDEN[name][1]
    assert digest == GOLDEN[name][0], f"{name}: the outputs differ from the recorded stream"


def test_output_bytes_see_one_ulp() -> None:
    """The digest is of the bytes: a command nudged by one ulp encodes differently (the
    comparison can fail on the smallest change)."""
    import numpy as np

    from tdacm.control import core as cc

    v = np.array([0.01, -0.02, 0.0])
    a = core_stream._bytes(cc.VehicleCmd(5, v, 0.1, False))
    b = core_stream._bytes(cc.VehicleCmd(5, np.nextafter(v, np.inf), 0.1, False))
    assert a != b
    assert a == core_stream._bytes(cc.VehicleCmd(5, v.copy(), 0.1, False))
