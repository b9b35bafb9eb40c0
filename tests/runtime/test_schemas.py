"""The wire contract: generated code is fresh, every topic has a typed header, and a client that
knows only schemas/*.proto (compiled by its own protoc) decodes our bytes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from schemas.generate import stale_files
from schemas.registry import TOPIC_TYPES, type_by_name, type_for_topic

REPO = Path(__file__).resolve().parents[2]


def test_generated_code_is_not_stale() -> None:
    assert stale_files() == []


def test_every_tdacm_topic_type_has_a_header() -> None:
    for topic, cls in TOPIC_TYPES.items():
        name = cls.DESCRIPTOR.full_name
        if name.startswith("tdacm."):
            header = cls.DESCRIPTOR.fields_by_name.get("header")
            assert header is not None and header.number == 1, topic
            assert header.message_type.full_name == "tdacm.v1.Header"
        else:
            assert name.startswith("foxglove."), topic
    assert type_for_topic("health/sim").DESCRIPTOR.full_name == "tdacm.v1.Health"
    assert type_by_name("tdacm.v1.WrenchStamped") is TOPIC_TYPES["force/wrench"]


def test_twists_and_wrenches_have_named_parts() -> None:
    for name in ("tdacm.v1.Twist", "tdacm.v1.Wrench"):
        fields = type_by_name(name).DESCRIPTOR.fields_by_name
        assert set(fields) == {"angular", "linear"}


def test_foreign_client_compiled_from_protos_decodes(tmp_path: Path) -> None:
    """protoc into a fresh folder, import there in a separate interpreter, decode our bytes."""
    from grpc_tools import protoc

    out = tmp_path / "client"
    out.mkdir()
    protos = sorted(str(p.relative_to(REPO)) for p in (REPO / "schemas").glob("*.proto"))
    assert protoc.main(["protoc", f"-I{REPO}", f"--python_out={out}", *protos]) == 0
    from schemas import force_pb2

    m = force_pb2.WrenchStamped(status=3)
    m.header.stamp_ns = 42
    m.wrench.linear.z = 2.5
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); "
        "from schemas import force_pb2 as f; m = f.WrenchStamped(); "
        "m.ParseFromString(bytes.fromhex(sys.argv[2])); "
        "assert f.__file__.startswith(sys.argv[1]), f.__file__; "
        "print(m.header.stamp_ns, m.wrench.linear.z, m.status)"
    )
    res = subprocess.run([sys.executable, "-c", code, str(out), m.SerializeToString().hex()],
                         capture_output=True, text=True, cwd=tmp_path, check=True)
    assert res.stdout.split() == ["42", "2.5", "3"]
