"""The shipped gains files are the only place a tuned or hand-set gain is written (issue 19 item
4): each ``tdacm/control/gains/<law>_<plant>.yaml`` parses, names the law and plant of its file
name, has its provenance and, on the full plant, its k_e_hat; the controllers built from them are
the ones the experiments and the controller service run; and no number of theirs is written
again in the code of tdacm/, services/, tools/ or benchmarks/."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tdacm.control.gains import (
    CONTROLLERS,
    GainsFile,
    HandSetProvenance,
    Provenance,
    full_gains,
    packaged_gains,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import HybridParams
from tdacm.errors import ConfigError
from tdacm.experiments import scenarios as scn

ROOT = Path(__file__).resolve().parents[2]
GAINS_DIR = ROOT / "tdacm" / "control" / "gains"
PLANTS = ("ideal", "full")
CODE = ("tdacm", "services", "tools", "benchmarks")


def _files() -> dict[str, GainsFile]:
    return {p.stem: parse_gains_yaml(p.read_text(), str(p)) for p in sorted(GAINS_DIR.glob("*.yaml"))}


def test_every_file_parses_names_its_law_and_plant_and_has_provenance() -> None:
    files = _files()
    assert sorted(files) == sorted(f"{law}_{plant}" for law in CONTROLLERS for plant in PLANTS)
    for stem, f in files.items():
        assert f"{f.law}_{f.plant}" == stem
        assert packaged_gains(f.law, f.plant) == f  # the loader reads the same file
        assert packaged_gains_path(f.law, f.plant).name == f"{stem}.yaml"
        pv = f.provenance
        if isinstance(pv, Provenance):  # written by the tuner: the command repeats the run
            assert pv.command.startswith("tdacm experiment tune") and pv.trials >= 1, stem
            assert pv.best_cost <= pv.default_cost, stem
        else:
            assert isinstance(pv, HandSetProvenance)
            assert (ROOT / pv.source).is_file(), (stem, pv.source)  # the derivation
            assert pv.commit and pv.date and pv.author, stem
        # the full plant's force gains are in the file's own k_e_hat; the ideal plant's in
        # the paper's wall (HybridParams' default)
        assert (f.k_e_hat is not None) == (f.plant == "full"), stem
        assert f.contact_stiffness() == (f.k_e_hat or HybridParams.k_e_hat)


def test_the_full_controller_runs_the_full_files() -> None:
    for law in CONTROLLERS:
        f = full_gains(law)
        assert f.plant == "full" and isinstance(f.provenance, HandSetProvenance)
        c = scn.full_controller(law)
        assert c.gains == f.model().build() and c.params.k_e_hat == f.k_e_hat


def test_a_full_file_without_k_e_hat_is_refused() -> None:
    text = packaged_gains_path("cismc", "full").read_text()
    cut = re.sub(r"(?m)^k_e_hat: .*\n", "", text)
    assert cut != text
    with pytest.raises(ConfigError, match=r"bad\.yaml: cismc: a full-plant file needs k_e_hat"):
        parse_gains_yaml(cut, "bad.yaml")
    with pytest.raises(ConfigError, match=r"provenance\.commit"):  # a hand-set file names its commit
        parse_gains_yaml(re.sub(r"(?m)^  commit: .*$", "  commit: HEAD", text), "bad.yaml")


# a whole number: not the start of an expression (k_e_hat=10.0 / 3.0) or of a longer name
NUMBER = r"([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)(?![\w.]|\s*[-+*/])"


def _numbers() -> list[tuple[str, str, float]]:
    """(file, gain, value) of every number in the shipped files, k_e_hat included."""
    out = []
    for stem, f in _files().items():
        out += [(stem, k, v) for k, v in f.gains.items()]
        if f.k_e_hat is not None:
            out.append((stem, "k_e_hat", f.k_e_hat))
    return out


def _distinctive(v: float) -> bool:
    """A number with six or more significant digits: written anywhere, it is the file's."""
    digits = re.sub(r"[eE].*$", "", repr(v)).replace("-", "").replace(".", "").strip("0")
    return len(digits) >= 6


def _written(rel: str, text: str, numbers: list[tuple[str, str, float]]) -> list[str]:
    found = []
    for stem, k, v in numbers:
        if _distinctive(v) and repr(v) in text:
            found.append(f"{rel}: {v!r} ({stem} {k})")
        # the gain named with its value: "K_x": 1.5, K_x=1.5 (a dict, a keyword)
        for m in re.finditer(rf"""\b{re.escape(k)}\b["']?\s*[:=]\s*{NUMBER}""", text):
            if float(m.group(1)) == v:
                found.append(f"{rel}: {m.group(0)} ({stem})")
    return found


def test_no_number_of_a_gains_file_is_written_in_code() -> None:
    numbers = _numbers()
    assert any(_distinctive(v) for *_, v in numbers) and not _distinctive(0.3)
    # the scan sees a file's number written again, and only that (built here, so that this
    # file does not hold them)
    pd, pro = full_gains("pd_pi"), packaged_gains("proposed", "ideal")
    q = '"'
    planted = (f"gains = {{{q}K_pf{q}: {pd.gains['K_pf']!r}, {q}K_p{q}: 7.25}}\n"
               f"make_controller('pd_pi', k_e_hat={pd.k_e_hat!r})\nC = {pro.gains['C1_f']!r}\n")
    assert sorted(_written("x.py", planted, numbers)) == sorted([
        f"x.py: K_pf{q}: {pd.gains['K_pf']!r} (pd_pi_full)",
        f"x.py: k_e_hat={pd.k_e_hat!r} (pd_pi_full)",
        f"x.py: {pro.gains['C1_f']!r} (proposed_ideal C1_f)",
    ])
    found: list[str] = []
    for top in CODE:
        for p in sorted((ROOT / top).rglob("*.py")):
            found += _written(p.relative_to(ROOT).as_posix(), p.read_text(), numbers)
    assert not found, found
