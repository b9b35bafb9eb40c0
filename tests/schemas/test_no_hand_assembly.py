"""No service assembles or splits an [angular; linear] 6-vector by hand: schemas.codec does.

An AST check over services/ (a regex would miss a part bound to a name first, and would flag
comments). It flags:

- ``<msg>.angular.x`` / ``<msg>.linear.z``: a twist or wrench part read or written component by
  component (``codec.decode_twist``/``decode_wrench``, ``encode_*`` do it);
- a list or tuple that holds both an ``.angular`` and a ``.linear``, or six ``.x/.y/.z``
  components: a 6-vector put together (``as_vector()``);
- a call that takes ``.angular``/``.linear`` (an argument or a keyword of that name) together
  with a 6-vector sliced at 3 (``V[:3]``, ``V[3:]``): a 6-vector split (``from_vector``);

and, for every wire vector (the field rules):

- a list or tuple of three or more ``.x/.y/.z/.w`` (or of segment ``.x1/.y1/.x2/.y2``): a
  position, quaternion or segment read field by field (``decode_vector3``, ``decode_pose``,
  ``decode_transform``, ``decode_lines``);
- ``out.x, out.y, out.z = ...`` or ``out.x = v[0]``: a message written from an array;
- ``np.array``/``np.asarray``/``list``/``tuple`` of ``<msg>.<f>``, ``<msg>.<f>.extend(...)``
  and ``*_pb2.Msg(<f>=...)``, where ``f`` is one of the repeated double fields of the bus's
  wire types (``s_d``, ``plane``, ``e_s``, ``K``, ``q``, ``values``, ..., read from the
  descriptors): a repeated field read or built by hand (``decode_reference``,
  ``controller_status``, ...).

A line that reads a field of the same name from something that is not protobuf (settings, a
MAVLink message) says so with ``# not protobuf``.

The checker is tested on snippets too, so that it cannot pass by seeing nothing.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("services",)
PARTS = {"angular", "linear"}
AXES = {"x", "y", "z"}
SEGMENT = {"x1", "y1", "x2", "y2"}
COORDS = AXES | {"w"} | SEGMENT
OPT_OUT = "# not protobuf"
"""A line that reads a field of the same name from something else (a settings object, a
MAVLink message) says so with this comment, and the field rules skip it."""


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


def _repeated_float_fields() -> frozenset[str]:
    """The repeated double/float fields of every wire type on the bus (s_d, plane, e_s, K, ...),
    from the descriptors, so that a new field is covered without editing this test."""
    from google.protobuf.descriptor import FieldDescriptor as F

    from schemas.registry import HEALTH_TYPE, TOPIC_TYPES

    names: set[str] = set()
    seen: set[str] = set()

    def walk(d: Any) -> None:
        if d.full_name in seen:
            return
        seen.add(d.full_name)
        for f in d.fields:
            if f.is_repeated and f.type in (F.TYPE_DOUBLE, F.TYPE_FLOAT):
                names.add(f.name)
            if f.message_type is not None:
                walk(f.message_type)

    for t in (*TOPIC_TYPES.values(), HEALTH_TYPE):
        walk(t.DESCRIPTOR)
    return frozenset(names)


REPEATED = _repeated_float_fields()
TO_ARRAY = {"array", "asarray", "asanyarray", "list", "tuple", "fromiter"}


def _call_name(node: ast.Call) -> str:
    f = node.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


def _is_indexed(node: ast.AST) -> bool:
    """``a[0]``, ``float(a[0, 1])``: one element of an array."""
    if isinstance(node, ast.Call) and _call_name(node) == "float" and len(node.args) == 1:
        node = node.args[0]
    return isinstance(node, ast.Subscript) and not isinstance(node.slice, ast.Slice)


def _is_coordinate(node: ast.AST) -> bool:
    return isinstance(node, ast.Attribute) and node.attr in COORDS


def _vector_read(elts: list[ast.expr]) -> bool:
    """(a.x, a.y, a.z), [q.x, q.y, q.z, q.w], [s.x1, s.y1]: a vector read field by field."""
    if not elts or not all(_is_coordinate(e) for e in elts):
        return False
    names = {e.attr for e in elts}  # type: ignore[attr-defined]
    return len(elts) >= 3 or bool(names & SEGMENT)


def _six_rules(node: ast.AST, where: str) -> list[str]:
    """The twist/wrench rules: parts read by component, a 6-vector put together or split."""
    if _is_component(node) and _is_part(node.value):  # type: ignore[attr-defined]
        return [f"{where}: .{node.value.attr}.{node.attr}"]  # type: ignore[attr-defined]
    if isinstance(node, ast.List | ast.Tuple):
        parts = {e.attr for e in node.elts if _is_part(e)}  # type: ignore[attr-defined]
        if parts == PARTS:
            return [f"{where}: a sequence of .angular and .linear"]
        if len(node.elts) == 6 and all(_is_component(e) for e in node.elts):
            return [f"{where}: a 6-vector of .x/.y/.z components"]
    if isinstance(node, ast.Call):
        args = [*node.args, *(k.value for k in node.keywords)]
        takes_part = any(_is_part(a) for a in args) or any(k.arg in PARTS for k in node.keywords)
        if takes_part and any(_is_half(a) for a in args):
            return [f"{where}: a 6-vector split at 3 into .angular/.linear"]
    return []


def _field_rules(node: ast.AST, where: str) -> list[str]:
    """A wire message's fields read into an array or written from one, field by field."""
    if isinstance(node, ast.List | ast.Tuple) and not isinstance(node.ctx, ast.Store) and (
            _vector_read(node.elts)):
        return [f"{where}: a vector read field by field (.x, .y, ...)"]
    if isinstance(node, ast.Assign):
        t = node.targets[0]
        if isinstance(t, ast.Tuple) and _vector_read(t.elts):
            return [f"{where}: a message's (.x, .y, ...) written field by field"]
        if _is_coordinate(t) and _is_indexed(node.value):
            return [f"{where}: a message's .{t.attr} written from an array element"]  # type: ignore[attr-defined]
    if isinstance(node, ast.Call):
        name = _call_name(node)
        if name in TO_ARRAY and node.args and isinstance(node.args[0], ast.Attribute) and (
                node.args[0].attr in REPEATED):
            return [f"{where}: {name}(<msg>.{node.args[0].attr}): a repeated field read by hand"]
        f = node.func
        if name == "extend" and isinstance(f, ast.Attribute) and isinstance(
                f.value, ast.Attribute) and f.value.attr in REPEATED:
            return [f"{where}: <msg>.{f.value.attr}.extend(...): a repeated field built by hand"]
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and (
                f.value.id.endswith("_pb2")) and any(k.arg in REPEATED for k in node.keywords):
            return [f"{where}: {f.value.id}.{f.attr}(<repeated>=...): a message built by hand"]
    return []


def violations(source: str, name: str = "<snippet>") -> list[str]:
    """Where ``source`` assembles or splits a twist/wrench 6-vector, or reads or writes a wire
    message's vector fields, by hand."""
    found = []
    lines = source.splitlines()
    for node in ast.walk(ast.parse(source, name)):
        line = getattr(node, "lineno", 0)
        if line and OPT_OUT in lines[line - 1]:
            continue
        where = f"{name}:{line}"
        found += _six_rules(node, where) + _field_rules(node, where)
    return found


def _files() -> list[Path]:
    return sorted(p for d in SCANNED for p in (ROOT / d).rglob("*.py")
                  if not p.name.endswith("_pb2.py"))


def test_no_service_assembles_a_six_vector_by_hand() -> None:
    files = _files()
    assert len(files) > 50, "the scan found too few files: wrong root?"
    found = [v for p in files for v in violations(p.read_text(), str(p.relative_to(ROOT)))]
    assert not found, "use schemas.codec (decode_*/encode_*, the message builders, " \
                      "decode_doubles; as_vector, from_vector):\n" + "\n".join(found)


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
    # the field rules: each of these stood in services/ before the codec took it over
    "p = np.array([p.x, p.y, p.z])",
    "rr.Transform3D(translation=[p.position.x, p.position.y, p.position.z])",
    "q = [q.x, q.y, q.z, q.w] if (q.x, q.y, q.z, q.w) != (0, 0, 0, 0) else [0, 0, 0, 1]",
    "strips = [[[ln.segment.x1, ln.segment.y1], [ln.segment.x2, ln.segment.y2]] for ln in m.lines]",
    "ln.segment.x1, ln.segment.y1 = float(seg[0, 0]), float(seg[0, 1])",
    "out.x = v[0]",
    "tf.translation.x, tf.translation.y, tf.translation.z = (float(c) for c in T[:3, 3])",
    "ev = ReferenceEvent(stamp, ids, np.array(m.s_d, dtype=float), np.array(m.s_d_dot))",
    "plane = tuple(m.plane)",
    "K = np.asarray(m.K, dtype=float).reshape(3, 3)",
    "s.e_s.extend(float(v) for v in o.e_s)",
    "msg = controller_pb2.Reference(s_d=ref.s_d[0].tolist(), f_dn=1.0)",
]
GOOD = [
    "F = codec.decode_wrench(m.wrench).as_vector()",
    "codec.encode_wrench(m.wrench, codec.Wrench.from_vector(F))",
    "yaw_rate = R[2] @ codec.decode_twist(m.twist).angular",
    "v = V[:3]",
    "codec.Twist(angular=w, linear=R.T @ v)",
    "s = x.linear",
    "r = codec.decode_reference(m)\nev = ReferenceEvent(r.stamp_ns, r.ids, r.s_d, r.s_d_dot)",
    "m = codec.reference(t, s_d, s_d_dot, 2.5, 0.0, plane)",
    "pipe.set_reference_features(np.asarray(s.s_d))  # not protobuf: settings",
    "x, y = pt[0], pt[1]",  # two plain coordinates: not a vector field of ours
    "ln.theta = float(theta)",
    "v = codec.decode_vector3(m.velocity)\nrow = [*v.tolist(), m.yaw_rate]",
]


@pytest.mark.parametrize("src", BAD)
def test_the_checker_flags_hand_assembly(src: str) -> None:
    assert violations(src), src


@pytest.mark.parametrize("src", GOOD)
def test_the_checker_passes_the_codec(src: str) -> None:
    assert violations(src) == [], src
