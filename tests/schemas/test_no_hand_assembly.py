"""No service assembles or splits an [angular; linear] 6-vector by hand: schemas.codec does.

An AST check over services/ (a regex would miss a part bound to a name first, and would flag
comments). It flags:

- ``<msg>.angular.x`` / ``<msg>.linear.z``: a twist or wrench part read or written component by
  component (``codec.decode_twist``/``decode_wrench``, ``encode_*`` do it);
- a list or tuple that holds both an ``.angular`` and a ``.linear``, or six ``.x/.y/.z``
  components: a 6-vector put together (``as_vector()``);
- a call that takes ``.angular``/``.linear`` (an argument or a keyword of that name) together
  with a 6-vector sliced at 3 (``V[:3]``, ``V[3:]``): a 6-vector split (``from_vector``).

The checker is tested on snippets too, so that it cannot pass by seeing nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("services",)
PARTS = {"angular", "linear"}
AXES = {"x", "y", "z"}


def _is_part(node: ast.AST) -> bool:
    return isinstance(node, ast.Attribute) and node.attr in PARTS


def _is_component(node: ast.AST) -> bool:
    return isinstance(node, ast.Attribute) and node.attr in AXES


def _const(node: ast.expr | None) -> object:
    return node.value if isinstance(node, ast.Constant) else None


def _is_half(node: ast.AST) -> bool:
    """``V[:3]``, ``V[3:]``, ``V[0:3]``, ``V[3:6]``: one half of a 6-vector."""
    if not isinstance(node, ast.Subscript) or not isinstance(node.slice, ast.Slice):
        return False
    sl = node.slice
    lo, hi = _const(sl.lower), _const(sl.upper)
    return sl.step is None and (lo, hi) in {(None, 3), (0, 3), (3, None), (3, 6)}


def violations(source: str, name: str = "<snippet>") -> list[str]:
    """Where ``source`` assembles or splits a twist/wrench 6-vector by hand."""
    found = []
    for node in ast.walk(ast.parse(source, name)):
        where = f"{name}:{getattr(node, 'lineno', 0)}"
        if _is_component(node) and _is_part(node.value):  # type: ignore[attr-defined]
            found.append(f"{where}: .{node.value.attr}.{node.attr}")  # type: ignore[attr-defined]
        elif isinstance(node, ast.List | ast.Tuple):
            parts = {e.attr for e in node.elts if _is_part(e)}  # type: ignore[attr-defined]
            if parts == PARTS:
                found.append(f"{where}: a sequence of .angular and .linear")
            elif len(node.elts) == 6 and all(_is_component(e) for e in node.elts):
                found.append(f"{where}: a 6-vector of .x/.y/.z components")
        elif isinstance(node, ast.Call):
            args = [*node.args, *(k.value for k in node.keywords)]
            takes_part = any(_is_part(a) for a in args) or any(
                k.arg in PARTS for k in node.keywords)
            if takes_part and any(_is_half(a) for a in args):
                found.append(f"{where}: a 6-vector split at 3 into .angular/.linear")
    return found


def _files() -> list[Path]:
    return sorted(p for d in SCANNED for p in (ROOT / d).rglob("*.py")
                  if not p.name.endswith("_pb2.py"))


def test_no_service_assembles_a_six_vector_by_hand() -> None:
    files = _files()
    assert len(files) > 50, "the scan found too few files: wrong root?"
    found = [v for p in files for v in violations(p.read_text(), str(p.relative_to(ROOT)))]
    assert not found, "use schemas.codec (decode_/encode_twist, _wrench; as_vector, " \
                      "from_vector):\n" + "\n".join(found)


BAD = [
    "F = np.array([w.angular.x, w.angular.y, w.angular.z, w.linear.x, w.linear.y, w.linear.z])",
    "m.wrench.linear.z = -2.5",
    "w.angular.x, w.angular.y, w.angular.z = F[0], F[1], F[2]",
    "a, li = m.wrench.angular, m.wrench.linear",
    "W.append((a.x, a.y, a.z, li.x, li.y, li.z))",
    "vec3(m.twist.angular, V[:3])",
    "vec3(out.linear, F[3:6])",
    "Twist(angular=V[0:3], linear=V[3:])",
    "x = np.concatenate([tw.angular, tw.linear])",
]
GOOD = [
    "F = codec.decode_wrench(m.wrench).as_vector()",
    "codec.encode_wrench(m.wrench, codec.Wrench.from_vector(F))",
    "yaw_rate = R[2] @ codec.decode_twist(m.twist).angular",
    "p = np.array([p.x, p.y, p.z])",  # a 3-vector is not the concern here
    "v = V[:3]",
    "codec.Twist(angular=w, linear=R.T @ v)",
    "s = x.linear",
]


@pytest.mark.parametrize("src", BAD)
def test_the_checker_flags_hand_assembly(src: str) -> None:
    assert violations(src), src


@pytest.mark.parametrize("src", GOOD)
def test_the_checker_passes_the_codec(src: str) -> None:
    assert violations(src) == [], src
