"""Gains as one typed model per law and the tuned gains as YAML files (issue 19 item 4):
the models map onto the laws' dataclasses, the files load to the same numbers and the same
controllers as before, bad files are refused with a clear error, and no gain default is written
twice."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tdacm.control.gains import (
    CONTROLLERS,
    GAIN_MODELS,
    CISMCGainModel,
    GainOverrides,
    GainsFile,
    HandSetProvenance,
    PDPIGainModel,
    ProposedGains,
    Provenance,
    dump_gains_yaml,
    law_gains,
    make_controller,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import CFTSMCGains, CISMCGains, PDPIGains
from tdacm.errors import ConfigError
from tests.control import gains_stream

ROOT = Path(__file__).resolve().parents[2]

# the flat name -> where it lands in the law's dataclass, written out here on its own
PROPOSED_PLACES = {
    "C1_s": "theta_s.C1", "C2_s": "theta_s.C2", "M_s": "theta_s.M", "N_s": "theta_s.N",
    "J_s": "theta_s.J", "Qexp_s": "theta_s.Qexp", "C1_f": "theta_f.C1", "C2_f": "theta_f.C2",
    "M_f": "theta_f.M", "N_f": "theta_f.N", "J_f": "theta_f.J", "Qexp_f": "theta_f.Qexp",
    "k_s": "k_s", "delta_s": "delta_s", "k_f": "k_f", "delta_f": "delta_f",
    "Gamma_s": "adaptive.Gamma_s", "Gamma_f": "adaptive.Gamma_f",
    "lambda_s": "adaptive.lambda_s",
}


def _at(obj: object, dotted: str) -> float:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return float(obj)  # type: ignore[arg-type]


def _tuned(law: str) -> GainsFile:
    return parse_gains_yaml(packaged_gains_path(law, "ideal").read_text())


def test_each_flat_gain_lands_in_its_place_and_the_defaults_are_the_dataclasses() -> None:
    default = CFTSMCGains()
    assert set(PROPOSED_PLACES) == set(ProposedGains.model_fields)
    for k, place in PROPOSED_PLACES.items():
        assert getattr(ProposedGains(), k) == _at(default, place), k
    # distinct values (each valid where it goes): each reaches its own place only
    bumped = {k: _at(default, p) * (1.0 + 0.01 * (i + 1)) if k not in ("N_s", "N_f")
              else _at(default, p) * (1.0 - 0.01 * (i + 1))
              for i, (k, p) in enumerate(PROPOSED_PLACES.items())}
    built = ProposedGains(**bumped).build("printed")
    for k, place in PROPOSED_PLACES.items():
        assert _at(built, place) == bumped[k], k
    assert built.adaptive.sign == "printed"
    assert built.basis_s == default.basis_s and built.basis_f == default.basis_f
    assert PDPIGainModel().build() == PDPIGains() and CISMCGainModel().build() == CISMCGains()
    for model, cls in ((PDPIGainModel, PDPIGains), (CISMCGainModel, CISMCGains)):
        vals = {k: 0.1 * (i + 1) for i, k in enumerate(model.model_fields)}
        assert model(**vals).build() == cls(**vals)  # type: ignore[arg-type]


def test_the_tuned_files_build_the_controllers_the_code_values_built() -> None:
    """tests/control/data/tuned_outputs.npz was written by the controllers built from the
    tuned gains as they lived in code (tdacm/control/tuned.py, before issue 19): the loaded
    files give every step's command and estimate bit for bit."""
    ref = np.load(gains_stream.REFERENCE)
    inputs = gains_stream.stream()
    for law in CONTROLLERS:
        f = _tuned(law)
        assert f.law == law and f.plant == "ideal"
        got = gains_stream.outputs(make_controller(law, f.model(), projection=True), inputs)
        for k, v in got.items():
            assert np.array_equal(v, ref[f"{law}.{k}"]), (law, k)
    # and the reference does tell gains apart: the hand defaults differ there
    hand = gains_stream.outputs(make_controller("proposed", projection=True), inputs)
    assert not np.array_equal(hand["q_dot_des"], ref["proposed.q_dot_des"])


def test_a_gains_file_round_trips_to_the_same_floats() -> None:
    awkward = {"K_p": 1.0000000000000004e-06, "K_d": 2e-5, "K_pf": 1.0 / 3.0, "K_if": 1e300}
    pv = Provenance(command="tdacm experiment tune --plant full", date="2026-12-22",
                    procedure="test", budget=4, seed=1, trials=4, best_cost=1.5, default_cost=2.5)
    f = GainsFile(law="pd_pi", plant="full", k_e_hat=10.0 / 3.0, gains=awkward, provenance=pv)
    back = parse_gains_yaml(dump_gains_yaml(f))
    assert back == f and back.gains == awkward and back.k_e_hat == 10.0 / 3.0
    hand = f.model_copy(update={"provenance": HandSetProvenance(
        origin="hand-set", source="docs/full_dynamics.md", commit="19001f3", date="2026-12-22")})
    assert parse_gains_yaml(dump_gains_yaml(hand)) == hand
    assert "set by hand for the full plant (docs/full_dynamics.md)" in dump_gains_yaml(hand)
    assert all(type(v) is float for v in back.gains.values())
    for law in CONTROLLERS:  # every shipped file names its provenance
        p = _tuned(law).provenance
        assert p.command.startswith("tdacm experiment tune") and p.trials >= 1 and p.date


def _yaml(law: str = "pd_pi", gains: str = "{K_p: 1.5, K_d: 0.1, K_pf: 2.0, K_if: 3.0}") -> str:
    return (f"law: {law}\nplant: ideal\ngains: {gains}\nprovenance: {{command: tdacm experiment "
            "tune, date: '2026-12-22', procedure: p, budget: 1, seed: 0, trials: 1, "
            "best_cost: 1.0, default_cost: 2.0}\n")


@pytest.mark.parametrize(("text", "says"), [
    (_yaml(gains="{K_p: 1.5, K_d: 0.1, K_pf: 2.0, K_if: 3.0, K_x: 1.0}"), "unknown gains ['K_x']"),
    (_yaml(gains="{K_p: 1.5, K_d: 0.1, K_pf: 2.0}"), "missing gains ['K_if']"),
    (_yaml(gains="{K_p: -1.5, K_d: 0.1, K_pf: 2.0, K_if: 3.0}"), "must be >= 0"),
    (_yaml(law="lqr"), "law"),
    (_yaml().replace("trials: 1, ", ""), "provenance.trials"),
    ("law: [unclosed", "not valid YAML"),
])
def test_a_bad_gains_file_is_refused_saying_why(text: str, says: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(says)) as e:
        parse_gains_yaml(text, "bad.yaml")
    assert "bad.yaml" in str(e.value)
    assert parse_gains_yaml(_yaml()).model() == PDPIGainModel(K_p=1.5, K_d=0.1, K_pf=2.0, K_if=3.0)


def test_law_gains_and_the_overrides_section() -> None:
    with pytest.raises(ConfigError, match="unknown gain 'C9'"):
        law_gains("proposed", {"C9": 1.0})
    with pytest.raises(ConfigError, match="are not the gains of cismc"):
        law_gains("cismc", PDPIGainModel())
    with pytest.raises(ConfigError, match="controller must be one of"):
        make_controller("lqr")
    base = _tuned("proposed").model()
    over = GainOverrides.model_validate({"proposed": {"C1_s": 0.7}, "pd_pi": {"K_p": 9.0}})
    got = over.apply(base)
    assert got.C1_s == 0.7 and got.model_dump() == {**base.model_dump(), "C1_s": 0.7}  # type: ignore[attr-defined]
    assert GainOverrides().apply(base) == base
    with pytest.raises(ConfigError, match="C1_s"):
        GainOverrides.model_validate({"proposed": {"C1_s": -1.0}}).apply(base)


GAIN_LITERAL = re.compile(r"""["'](\w+)["']\s*:\s*(-?[0-9][0-9.eE+-]*)\b""")
ALLOWED: set[str] = set()  # the hand-set full-plant gains are data too (<law>_full.yaml)


def _duplicates(rel: str, text: str, defaults: dict[str, float]) -> list[str]:
    found = [f"{rel}: {m.group(0)}" for m in GAIN_LITERAL.finditer(text)
             if m.group(1) in defaults and _num(m.group(2)) == defaults[m.group(1)]]
    return found + [f"{rel}: {old}" for old in ("DEFAULT" + "_GAINS", "FIXED" + "_PROPOSED")
                    if old in text]


def test_no_gain_default_is_written_twice() -> None:
    """A gain's default lives in its law's dataclass only: no ``"gain": <its default>`` literal
    anywhere else in the code or the tests, and none of the old flat tables."""
    defaults = {k: v for m in GAIN_MODELS.values() for k, v in m().model_dump().items()}
    # the scan sees a default written again, and only that
    # (the literals built here, so that this file does not hold them)
    q = '"'
    planted = f"{{{q}C1_s{q}: 1.0, {q}K_pf{q}: 5.0, {q}eta_f{q}: 0.7, {q}C9{q}: 1.0}}"
    assert _duplicates("x.py", planted, defaults) == [f"x.py: {q}C1_s{q}: 1.0",
                                                      f"x.py: {q}K_pf{q}: 5.0"]
    found = []
    for top in ("tdacm", "services", "tests", "tools"):
        for p in sorted((ROOT / top).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if rel not in ALLOWED:
                found += _duplicates(rel, p.read_text(), defaults)
    assert not found, found


def _num(s: str) -> float | None:
    try:
        return float(s)
    except ValueError:
        return None
