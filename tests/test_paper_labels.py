"""Citations of the paper are its ``\\label``s, and every label cited exists (issue 19 item 7).

The paper is ``../shared/paper/tdacm-hybrid-vision-force.tex`` beside the checkout (``shared/``
inside it, or ``$TDACM_PAPER``, also work). Its labels are also kept in ``docs/paper/labels.txt``:
where the paper is found, that snapshot must equal its labels; where it is not (a clone without
shared/), the checks run against the snapshot, so they never skip. Scanned:
the docstrings and comments of the Python files under tdacm/, services/, tests/, tools/ and docs/,
the comments of tdacm/'s YAML, and the Markdown under docs/, tdacm/, services/ plus
CONTRIBUTING.md and README.md. Three rules (docs/notation.md):

- every ``eq:``/``sec:``/``fig:``/``tab:``/``assum:``/``lemma:`` citation is a label of the paper;
- no section letter ("III-D", "Sec. IV-B", "section III"): the letters are not in the source;
  another work's section ("Renda et al. (2018) sec. III") is not the paper's and passes;
- each function of :data:`EQUATION_FUNCTIONS` (written by reading the code against the paper)
  cites its labels in its docstring.
"""

from __future__ import annotations

import ast
import functools
import io
import os
import re
import tokenize
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = "tdacm-hybrid-vision-force.tex"
SELF = Path(__file__).resolve()

PREFIXES = ("eq", "sec", "fig", "tab", "assum", "lemma")
"""Label prefixes a citation is recognised by: the paper's own (eq, fig, tab, assum, lemma) and
sec. Its unprefixed labels (feature_error_rate, s1, s4, s5) are cited by name and cannot be
misspelt into another label's prefix."""
CITATION = re.compile(
    r"(?<![\w-])(?:" + "|".join(PREFIXES) + r"):[A-Za-z0-9_](?:[A-Za-z0-9_:-]*[A-Za-z0-9_])?"
)
ROMAN = r"(?:VI|IV|V|III|II|I)"
SECTION_LETTER = re.compile(rf"\b{ROMAN}-[A-H]\b")
"""``III-D``, ``IV-B``, ``II-B/C``: a subsection by its letter."""
SECTION_NUMBER = re.compile(rf"(?<![\w.])(?i:sec(?:tion)?s?\.?)\s*{ROMAN}\b(?!-)")
"""``section III``, ``sec. IV``: a section by its Roman numeral."""
OTHER_WORK = re.compile(r"et al\.?,?\s*\(?\d{4}\)?[,;]?\s*$")
"""Text just before a section number that makes it another work's ("Renda et al. (2018) ")."""

EQUATION_FUNCTIONS: dict[str, tuple[str, ...]] = {
    # lines and IBVS
    "tdacm/lines.py::feature_error": ("eq:error_main",),
    "tdacm/lines.py::lines_in_camera": ("eq:error_main",),
    # the proposed law's compiled kernels (tdacm/control/_kernels.py)
    "tdacm/control/_kernels.py::adapt_W_hat_s": ("eq:adaptation_laws",),
    "tdacm/control/_kernels.py::adapt_W_hat_f": ("eq:adaptation_laws",),
    "tdacm/control/_kernels.py::estimates": ("eq:final_control_law",),
    "tdacm/control/_kernels.py::compose_printed": ("eq:final_control_law",),
    "tdacm/lines.py::interaction_matrix": ("eq:interaction_matrix",),
    "tdacm/lines.py::stack_interaction": ("feature_error_rate", "eq:interaction_matrix"),
    "tdacm/lines.py::twist_tip_to_camera": ("eq:twist_SE3",),  # the unlabelled Ad_{c g_t} after it
    # the proposed law and its parts
    "tdacm/control/shaping.py::sig": ("eq:theta_FNFTSM",),
    "tdacm/control/shaping.py::ThetaParams": ("eq:theta_FNFTSM",),
    "tdacm/control/shaping.py::Theta": ("eq:theta_FNFTSM",),
    "tdacm/control/shaping.py::Theta_scalar": ("eq:theta_FNFTSM",),
    "tdacm/control/shaping.py::sat": ("eq:sat_s", "eq:sat_f"),
    "tdacm/control/shaping.py::sat_scalar": ("eq:sat_f",),
    "tdacm/control/rbf.py::RBFBasis": ("eq:uncertain_parts",),
    "tdacm/control/adaptive.py::AdaptiveParams": ("eq:adaptation_laws",),
    "tdacm/control/adaptive.py::W_hat_s_dot": ("eq:adaptation_laws",),
    "tdacm/control/adaptive.py::W_hat_f_dot": ("eq:adaptation_laws",),
    "tdacm/control/linalg.py::lambda_1": ("assum:decoupler",),
    "tdacm/control/composition.py::compose": ("eq:final_control_law",),
    "tdacm/control/laws.py::CFTSMCGains": ("eq:final_control_law", "eq:adaptation_laws"),
    "tdacm/control/laws.py::CFTSMC": ("eq:final_control_law", "eq:adaptation_laws"),
    # f_n = Q Ad*_{t g_f} F_f: unlabelled, located by the label before it
    "tdacm/control/core.py::normal_force": ("eq:error_main",),
    "tdacm/devices/ft_filter.py::wrench_ft_to_tip": ("eq:error_main",),
    # the contact model and Q
    "tdacm/model/tool.py::ToolAxis": ("eq:force_rate",),
    "tdacm/model/tool.py::tool_axis": ("eq:force_rate",),
    "tdacm/experiments/plant.py::normal_force": ("eq:force_rate",),
    # kinematics
    "tdacm/model/_kernels.py::arm_pass": ("eq:twist_SE3", "eq:jacobian_general"),
    "tdacm/model/system.py::CoupledSystem.jacobian": ("eq:jacobian_general",),
    "tdacm/model/system.py::CoupledSystem.jacobian_dot": ("eq:jacobian_general",),
    "tdacm/model/system.py::CoupledSystem.jacobian_dot_nu": ("eq:jacobian_general",),
    "tdacm/model/system.py::CoupledSystem.camera_jacobian": ("eq:jacobian_general",),
    # the tests' force profiles, printed beside their figures
    "tdacm/trajectories.py::square_force": ("fig:TestB",),
    "tdacm/trajectories.py::infinity_force": ("fig:TestC",),
}
"""``path::qualname`` -> the labels its docstring must cite. Functions of the virtual camera
(``tdacm.lines.virtual_camera`` and kin) are not here: the paper's subsection has neither an
equation nor a label, and they cite it by its title."""


# ------------------------------------------------------------------------------- the paper


SNAPSHOT = ROOT / "docs" / "paper" / "labels.txt"


def paper_path() -> Path | None:
    env = os.environ.get("TDACM_PAPER")
    candidates = [Path(env)] if env else []
    candidates += [ROOT.parent / "shared" / "paper" / PAPER, ROOT / "shared" / "paper" / PAPER]
    return next((c for c in candidates if c.is_file()), None)


def snapshot_labels() -> set[str]:
    lines = SNAPSHOT.read_text(encoding="utf-8").splitlines()
    return {ln.strip() for ln in lines if ln.strip() and not ln.startswith("#")}


def paper_labels(tex: str) -> set[str]:
    """Every ``\\label{...}`` outside LaTeX comments (an unescaped % to the end of the line)."""
    text = "\n".join(re.sub(r"(?<!\\)%.*", "", line) for line in tex.splitlines())
    return set(re.findall(r"\\label\{([^{}]+)\}", text))


@pytest.fixture(scope="module")
def labels() -> set[str]:
    path = paper_path()
    if path is None:  # no shared/ beside this clone: the snapshot stands in for the paper
        found = snapshot_labels()
    else:
        found = paper_labels(path.read_text(encoding="utf-8"))
        assert snapshot_labels() == found, f"{SNAPSHOT} is stale: regenerate it from {path}"
    # the parse itself: labels of the law, a figure, the table and an unprefixed one
    assert {"eq:final_control_law", "fig:TestB", "tab:comparison", "feature_error_rate"} <= found
    return found


# ------------------------------------------------------------------------- what is scanned


Text = tuple[str, int, str]
"""(path relative to the root, first line, text): one docstring, comment or document."""


def python_texts(path: Path, rel: str) -> Iterator[Text]:
    """The docstrings and the comments of one Python file: every string that is a statement of
    its own (module, class and function docstrings, and those under a constant or a field)."""
    src = path.read_text(encoding="utf-8")
    for node in ast.walk(ast.parse(src)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            yield rel, node.lineno, node.value.value
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            yield rel, tok.start[0], tok.string


def sources(root: Path = ROOT) -> Iterator[Text]:
    for top in ("tdacm", "services", "tests", "tools", "docs"):
        for p in sorted((root / top).rglob("*.py")):
            if p.resolve() != SELF and ".venv" not in p.parts:
                yield from python_texts(p, p.relative_to(root).as_posix())
    for p in sorted((root / "tdacm").rglob("*.yaml")):
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            if "#" in line:
                yield p.relative_to(root).as_posix(), i, line[line.index("#"):]
    docs = [root / "CONTRIBUTING.md", root / "README.md"]
    for top in ("docs", "tdacm", "services"):
        docs += sorted((root / top).rglob("*.md"))
    for p in docs:
        if p.is_file():
            yield p.relative_to(root).as_posix(), 1, p.read_text(encoding="utf-8")


@functools.cache
def all_sources() -> tuple[Text, ...]:
    """:func:`sources` of the checkout, read once for the tests that scan it."""
    return tuple(sources())


def _where(rel: str, line: int, text: str, start: int) -> str:
    return f"{rel}:{line + text.count(chr(10), 0, start)}"


def unknown_labels(texts: Iterable[Text], known: set[str]) -> list[str]:
    return [f"{_where(rel, line, text, m.start())}: {m.group()}"
            for rel, line, text in texts for m in CITATION.finditer(text)
            if m.group() not in known]


def section_letters(texts: Iterable[Text]) -> list[str]:
    out = []
    for rel, line, text in texts:
        for m in (*SECTION_LETTER.finditer(text), *SECTION_NUMBER.finditer(text)):
            if SECTION_NUMBER.fullmatch(m.group()) and OTHER_WORK.search(text[:m.start()][-40:]):
                continue
            out.append(f"{_where(rel, line, text, m.start())}: {m.group()!r}")
    return out


def docstring_of(rel: str, qualname: str, root: Path = ROOT) -> str | None:
    """The docstring of ``qualname`` (``Class.method`` or ``function``) in the file ``rel``;
    raises LookupError when the file has no such definition."""
    scope: list[ast.stmt] = ast.parse((root / rel).read_text(encoding="utf-8")).body
    node: ast.AST | None = None
    for name in qualname.split("."):
        node = next((n for n in scope if isinstance(n, ast.ClassDef | ast.FunctionDef)
                     and n.name == name), None)
        if node is None:
            raise LookupError(f"{rel} has no {qualname}")
        scope = node.body  # type: ignore[attr-defined]
    return ast.get_docstring(node)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------- tests


def test_every_cited_label_is_in_the_paper(labels: set[str]) -> None:
    bad = unknown_labels(all_sources(), labels)
    assert not bad, "labels the paper does not have:\n" + "\n".join(bad)


def test_no_section_letters() -> None:
    bad = section_letters(all_sources())
    assert not bad, "cite the paper's \\label, not a section letter:\n" + "\n".join(bad)


@pytest.mark.parametrize("where", sorted(EQUATION_FUNCTIONS))
def test_equation_functions_cite_their_labels(where: str, labels: set[str]) -> None:
    rel, qualname = where.split("::")
    wanted = EQUATION_FUNCTIONS[where]
    assert set(wanted) <= labels, f"{where}: the table names labels the paper lacks"
    doc = docstring_of(rel, qualname)
    assert doc, f"{where} implements {', '.join(wanted)} and has no docstring"
    cited = set(re.findall(r"(?<![\w:-])\w(?:[\w:-]*\w)?", doc))
    missing = [w for w in wanted if w not in cited]
    assert not missing, f"{where} does not cite {missing}: {doc.splitlines()[0]!r}"


def test_the_checks_catch_what_they_are_for(tmp_path: Path) -> None:
    """Negative control on a file written here: a wrong label, section letters in several
    spellings, another work's section, a function without its label."""
    f = tmp_path / "tdacm" / "m.py"
    f.parent.mkdir()
    f.write_text('"""The law (paper III-D, eq:final_control_law; sec. IV-B).\n\nAs Renda et al.'
                 ' (2018) sec. III does; also eq:final_control_laws."""\n\n\n'
                 'def law():  # section III, cf. Sec. V\n    """Nothing cited."""\n\n\n'
                 'X = 1\n"""A constant (paper section IV)."""\n')
    texts = list(python_texts(f, "tdacm/m.py"))
    known = {"eq:final_control_law"}
    assert unknown_labels(texts, known) == ["tdacm/m.py:3: eq:final_control_laws"]
    assert sorted(section_letters(texts)) == [
        "tdacm/m.py:11: 'section IV'", "tdacm/m.py:1: 'III-D'", "tdacm/m.py:1: 'IV-B'",
        "tdacm/m.py:6: 'Sec. V'", "tdacm/m.py:6: 'section III'",
    ]
    assert docstring_of("tdacm/m.py", "law", tmp_path) == "Nothing cited."
    with pytest.raises(LookupError):
        docstring_of("tdacm/m.py", "Law.step", tmp_path)
    # and the paper's parse skips commented-out labels
    assert paper_labels("\\label{eq:a} % \\label{eq:b}\n% \\label{eq:c}\n50\\% \\label{eq:d}") \
        == {"eq:a", "eq:d"}
