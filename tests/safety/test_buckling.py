"""The buckling guard (tdacm/buckling.py) alone and in the supervisor, on synthetic samples."""

from __future__ import annotations

import numpy as np
import pytest

from services.safety.service import SafetySettings
from tdacm import buckling as bk
from tdacm import safety as sf
from tdacm.errors import ConfigError, ShapeError

MS = 1_000_000
LIMIT = 1.085  # the seed_probe chain limit (N)


def supervisor(**kw: object) -> sf.SafetySupervisor:
    bp = bk.BucklingParams(LIMIT, label="seed_probe")
    return sf.SafetySupervisor(sf.SafetyParams(contact_axis_ft=(1.0, 0.0, 0.0), buckling=bp,
                                               **kw))  # type: ignore[arg-type]


def feed(sup: sf.SafetySupervisor, k: int, f_n: float, q_dot: float = 0.01,
         yaw_rate: float = 0.0, f_dn: float = 0.8) -> sf.Decision:
    """One 1 ms step of every input: push f_n (N), strain rate norm, yaw rate, the reference."""
    t = k * MS
    sup.on_reference_force(f_dn)
    sup.on_wrench(t, t, (0.0, 0.0, 0.0, f_n, 0.0, 0.0))
    sup.on_lines(t, t, [0.1, 0.2, 1.0, 0.1])
    sup.on_vehicle(t, t, (0.0, -1.0, 1.0), (0.0, 0.0, 0.0), True, yaw_rate)
    sup.on_arm(t, (q_dot, 0.0, 0.0, 0.0))
    return sup.evaluate(t, t)


def run(sup: sf.SafetySupervisor, ks: range, **kw: float) -> sf.Decision:
    d = None
    for k in ks:
        d = feed(sup, k, **kw)
    assert d is not None
    return d


def test_steady_push_below_the_limit_stays_ok() -> None:
    """0.8 N held with quasi-static strain rates (0.03 1/(m s)) and a small yaw rate: OK."""
    d = run(supervisor(), range(1, 500), f_n=0.8, q_dot=0.03, yaw_rate=0.05)
    assert d.level == sf.Level.OK and not d.latched


def test_reference_past_the_margin_is_refused_before_the_push() -> None:
    """f_dn 2.5 N (the paper's) out of contact: HOLD at once, latched, reason buckling; the
    operator's reset is refused while the reference asks for it, accepted once it does not."""
    sup = supervisor()
    d = run(sup, range(1, 10), f_n=0.0, f_dn=2.5)
    assert d.level == sf.Level.HOLD and d.latched
    assert any(r.startswith("buckling: reference f_dn 2.50 N > 0.90 x chain limit 1.085 N")
               for r in d.reasons), d.reasons
    ok, why = sup.reset(10 * MS, 10 * MS)
    assert not ok and "buckling" in why
    feed(sup, 11, f_n=0.0, f_dn=0.9 * LIMIT - 0.01)
    assert sup.reset(12 * MS, 12 * MS)[0]
    assert feed(sup, 13, f_n=0.0, f_dn=0.9 * LIMIT - 0.01).level == sf.Level.OK


def test_force_past_the_limit_retreats() -> None:
    sup = supervisor()
    assert run(sup, range(1, 100), f_n=1.0).level == sf.Level.OK
    d = feed(sup, 100, f_n=1.1)
    assert d.level == sf.Level.RETREAT and d.latched
    assert any(r.startswith("buckling: contact force 1.10 N > 1.00 x") for r in d.reasons)
    assert d.retreat_direction == (0.0, -1.0, 0.0)


def test_growing_strain_rates_in_contact_retreat_a_spike_does_not() -> None:
    sup = supervisor()
    run(sup, range(1, 100), f_n=0.9)
    # one wild sample lifts one 50 ms block's mean past 0.5, but nothing grows
    assert feed(sup, 100, f_n=0.9, q_dot=50.0).level == sf.Level.OK
    assert run(sup, range(101, 260), f_n=0.9).level == sf.Level.OK
    d = None
    for k in range(260, 500):  # the mode grows: |q_dot| doubling every 20 ms from 0.05
        d = feed(sup, k, f_n=0.9, q_dot=0.05 * 2 ** ((k - 260) / 20))
        if d.latched:
            break
    assert d is not None and d.level == sf.Level.RETREAT
    assert any(r.startswith("buckling: strain rates") and "growing over 3 x 50 ms" in r
               for r in d.reasons), d.reasons
    # a block mean past 0.5 comes after the rate itself passes 0.5 (k = 326), within 2 blocks
    assert 326 <= k < 430


def test_steady_fast_rates_in_contact_do_not_trip() -> None:
    """A rate that is high but not growing (a ring that settles, a steady vibration)."""
    d = run(supervisor(), range(1, 400), f_n=0.9, q_dot=0.8, yaw_rate=0.4)
    assert d.level == sf.Level.OK


def test_rates_out_of_contact_do_not_trip() -> None:
    """Free flight moves the arm and the yaw fast: not a buckling sign."""
    d = run(supervisor(), range(1, 300), f_n=0.0, q_dot=3.0, yaw_rate=1.0)
    assert d.level == sf.Level.OK


def test_growing_yaw_rate_in_contact_retreats() -> None:
    sup = supervisor()
    run(sup, range(1, 100), f_n=0.9)
    d = None
    for k in range(100, 400):
        d = feed(sup, k, f_n=0.9, yaw_rate=0.02 * 2 ** ((k - 100) / 20))
        if d.latched:
            break
    assert d is not None and d.level == sf.Level.RETREAT
    assert any(r.startswith("buckling: yaw rate") and "> 0.30, growing" in r
               for r in d.reasons), d.reasons


def test_nan_strain_rates_trip() -> None:
    sup = supervisor()
    run(sup, range(1, 10), f_n=0.0)
    d = run(sup, range(10, 12), f_n=0.0, q_dot=float("nan"))
    assert d.latched and any("invalid arm/state" in r for r in d.reasons)


def test_guard_off_is_the_supervisor_as_before() -> None:
    sup = sf.SafetySupervisor(sf.SafetyParams(contact_axis_ft=(1.0, 0.0, 0.0)))
    d = run(sup, range(1, 200), f_n=1.5, q_dot=3.0, yaw_rate=1.0, f_dn=2.5)
    assert d.level == sf.Level.OK


def test_params_and_settings() -> None:
    with pytest.raises(ConfigError):
        bk.BucklingParams(0.0)
    with pytest.raises(ConfigError):
        bk.BucklingParams(1.0, strain_rate_max=-1.0)
    with pytest.raises(ConfigError, match="no chain limit"):
        bk.chain_limit("nope")
    assert bk.BucklingParams.for_preset("experiment").chain_limit_N == 1.393
    assert SafetySettings().params().buckling is None  # kinematic plant: off, as before
    p = SafetySettings(plant_dynamics="full", model_preset="seed_probe").params().buckling
    assert p is not None and p.chain_limit_N == bk.CHAIN_LIMITS_N["seed_probe"]
    assert p.contact_N == SafetySettings().contact_threshold_N
    assert SafetySettings(plant_dynamics="full", buckling_guard=False).params().buckling is None
    p = SafetySettings(buckling_guard=True, buckling_chain_limit_N=2.0).params().buckling
    assert p is not None and p.chain_limit_N == 2.0


@pytest.mark.slow
@pytest.mark.parametrize("preset", sorted(bk.CHAIN_LIMITS_N))
def test_precomputed_chain_limits_match_the_envelope(preset: str) -> None:
    """The supervisor's table is the envelope's computation (about 30 s of CPU each)."""
    from tdacm.model.envelope import chain_critical_load

    f = chain_critical_load(preset, basis=bk.CHAIN_LIMIT_BASIS)
    assert np.isclose(bk.CHAIN_LIMITS_N[preset], f, rtol=2e-3), (preset, f)


def test_the_bending_rate_is_the_rms_of_the_strain_rate_field_on_any_basis() -> None:
    """strain_gram against the exact integrals of the monomial basis on [0, 1] (int s^(k+l) =
    1/(k+l+1)), and the guard's rate: sqrt(q_dot^T M q_dot), ||q_dot|| on one constant section,
    and on the quadratic basis the RMS of the field, not of its coefficients."""
    from tdacm.model.basis import discretise, strain_gram
    from tdacm.model.params import SimParams

    quad = SimParams.preset("seed_probe").with_basis("quadratic").arm
    M = strain_gram(discretise(quad))
    n_s = 4  # torsion, bend_y, bend_z, extension; coordinates ordered by power, then strain
    exact = np.zeros((12, 12))
    for k in range(3):
        for j in range(3):
            for s in range(n_s):
                exact[k * n_s + s, j * n_s + s] = 1.0 / (k + j + 1)
    assert np.allclose(M, exact, atol=1e-12)
    const = strain_gram(discretise(SimParams.preset("seed_probe").arm))
    assert np.allclose(const, np.eye(4), atol=1e-12)
    # a bend_y rate growing along the arm, kappa_dot(s) = c s: the field's RMS is c/sqrt(3),
    # its coefficients' norm c; a mode growing from c = 0.6 to 0.8 crosses 0.5 on the raw norm
    # only: with the basis's metric the guard holds, without it (the old rate) it trips
    def grows(metric: tuple[tuple[float, ...], ...] | None) -> list[str | None]:
        g = bk.BucklingGuard(bk.BucklingParams(LIMIT, strain_metric=metric))
        out = []
        for k in range(400):
            g.force(0.9)
            qd = np.zeros(12)
            qd[1 * n_s + 1] = 0.6 + 0.2 * k / 400
            out.append(g.strain_rates(k * MS, qd))
        return out

    assert all(r is None for r in grows(tuple(map(tuple, M))))
    assert any(r is not None for r in grows(None))
    g = bk.BucklingGuard(bk.BucklingParams(LIMIT, strain_metric=tuple(map(tuple, M))))
    g.force(0.9)
    with pytest.raises(ShapeError, match="12 strain rates"):  # arm/state on another basis
        g.strain_rates(0, np.zeros(4))
