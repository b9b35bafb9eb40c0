"""Bit-identity of the model's and the plant's step across a performance change: every
configuration of tests/model/step_stream.py stepped 300 times, the sha256 of every step's state
compared with ``data/step_golden.json``.

The digests were recorded from the code before the step path's speed-up (main at 6718ca6) on
this x86-64 box, one set per numpy and numba version (numba compiles the kernels; numpy's
OpenBLAS computes their matrix products, whose summation order is the BLAS kernel's). On a
version pair with no recorded set the comparison is skipped, saying so; record one from the
reference code (``python -m tests.model.step_stream --write``) before it can judge a change.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.model import step_stream

RECORDED = json.loads(step_stream.GOLDEN.read_text())
GOLDEN = RECORDED.get(step_stream.env_key())
needs_golden = pytest.mark.skipif(
    GOLDEN is None,
    reason=f"no digests recorded for {step_stream.env_key()} (recorded: {sorted(RECORDED)})")


def test_every_recorded_set_covers_every_configuration() -> None:
    for env, digests in RECORDED.items():
        assert sorted(digests) == sorted(step_stream.configurations()), env


@needs_golden
@pytest.mark.parametrize("name", step_stream.configurations())
def test_stepped_states_bit_identical(name: str) -> None:
    assert GOLDEN is not None
    assert step_stream.digest(name) == GOLDEN[name], f"{name}: the stepped states differ"


def test_state_bytes_see_one_ulp() -> None:
    """The digest is of the bytes: a state nudged by one ulp in one coordinate hashes
    differently."""
    from tdacm.model.params import SimParams
    from tdacm.model.system import CoupledSystem

    S = CoupledSystem(SimParams.preset("seed"))
    s = S.initial_state()
    t = S.state_from(s, q=np.nextafter(s.q, np.inf))
    assert step_stream._state_bytes(s) != step_stream._state_bytes(t)
    assert step_stream._state_bytes(s) == step_stream._state_bytes(S.state_from(s))
