"""A reference repeated with equal values (the reference service sends its set-point at 100 Hz)
changes nothing: the core keeps the held event and the geometry computed from it, and its
outputs are bit for bit those of the stream that sends each reference once."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tdacm.control import core as cc
from tests.control import core_stream

MS = 1_000_000


class _Repeating:
    """The core, with a fresh copy (new arrays, the wrench's stamp) of the held reference fed
    before every 10th wrench, as the service receives it."""

    def __init__(self, core: cc.ControllerCore) -> None:
        self.core, self.params, self.repeats = core, core.params, 0

    def step(self, ev: cc.Event) -> list[cc.Output]:
        ref = self.core.state.reference
        if isinstance(ev, cc.WrenchEvent) and ev.stamp_ns % (10 * MS) == 0 and ref is not None:
            copy = replace(ref, stamp_ns=ev.stamp_ns, s_d=np.array(ref.s_d),
                           s_d_dot=np.array(ref.s_d_dot))
            assert self.core.step(copy) == []
            assert self.core.state.reference is ref  # kept: its geometry stays valid
            self.repeats += 1
        return self.core.step(ev)


@pytest.mark.parametrize("name", ["proposed/camera", "proposed/full-strains/reference",
                                  "pd_pi/full-tendons/paper"])
def test_repeated_references_give_the_same_outputs(name: str) -> None:
    plain = core_stream.run(core_stream.build(name))
    rep = _Repeating(core_stream.build(name))
    assert core_stream.run(rep) == plain  # type: ignore[arg-type]
    assert rep.repeats > 100
    assert rep.core.state.reference.f_dn == 1.0  # the stream's change at 0.8 s was taken


def test_a_changed_value_is_a_new_reference() -> None:
    ref = cc.ReferenceEvent(0, (0, 1), np.array([0.1, 0.2, 0.3, 0.4]), np.zeros(4), 0.5, 0.0)
    core = cc.ControllerCore(core_stream.build("proposed/camera").params)
    core.step(ref)
    for change in ({"s_d": np.array([0.1, 0.2, 0.3, 0.41])}, {"s_d_dot": np.full(4, 1e-3)},
                   {"f_dn": 0.6}, {"f_dn_dot": -0.0}, {"ids": (1, 0)},
                   {"plane_w": (0.0, 1.0, 0.0, -0.5)}):
        new = replace(ref, stamp_ns=1, **change)
        core.step(new)
        assert core.state.reference is new, change  # -0.0 is not 0.0: a sign would see it
        core.step(ref)
        assert core.state.reference is ref
