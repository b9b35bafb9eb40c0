"""Bit-identity of the controller core across a performance change: a recorded event stream
(tests/control/core_stream.py) through every law on the camera core and on the model core, the
sha256 of every output field compared with ``data/core_golden.json``.

The digests were recorded from the code before the per-wrench kernels (main at e2c3bbc) on this
x86-64 box with numpy's OpenBLAS, one set per numpy version: the newest numpy, and the lowest
the package allows (2.0.0, which CI installs; there the reference code and the current one
gave the same digests too). Six configurations (the model core with tendon inputs) differ
between the two numpy versions: a matrix product's summation order is the BLAS kernel's. On a
numpy with no recorded set the comparison is skipped, saying so; record one from the reference
code (``python -m tests.control.core_stream --write``) before it can judge a change there.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.control import core_stream

RECORDED = json.loads((Path(__file__).parent / "data" / "core_golden.json").read_text())
ENV = f"numpy {np.__version__}"
GOLDEN = RECORDED.get(ENV)
needs_golden = pytest.mark.skipif(
    GOLDEN is None, reason=f"no digests recorded for {ENV} (recorded: {sorted(RECORDED)})")


def test_every_recorded_set_covers_every_configuration() -> None:
    for env, digests in RECORDED.items():
        assert sorted(digests) == sorted(core_stream.configurations()), env


@needs_golden
@pytest.mark.parametrize("name", core_stream.configurations())
def test_core_outputs_bit_identical(name: str) -> None:
    assert GOLDEN is not None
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
