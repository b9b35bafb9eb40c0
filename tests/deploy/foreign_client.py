"""A client that knows only schemas/*.proto: run as ``python -I foreign_client.py OUT ENDPOINT``.

It compiles the protos with its own protoc into OUT, joins the router with plain Zenoh (no
project code), decodes one sample of every topic with the type named in the sample's encoding,
and prints JSON {topic: type} of what it decoded. Foxglove types come from foxglove's package.
"""

import importlib
import json
import sys
import threading
import time
from pathlib import Path

out, endpoint, protos_root = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
from grpc_tools import protoc  # noqa: E402

(out / "schemas").mkdir(parents=True, exist_ok=True)
(out / "schemas" / "__init__.py").write_text("")
protos = sorted(str(p.relative_to(protos_root)) for p in (protos_root / "schemas").glob("*.proto"))
assert protoc.main(["protoc", f"-I{protos_root}", f"--python_out={out}", *protos]) == 0
sys.path.insert(0, str(out))
classes = {}
for p in protos:
    mod = importlib.import_module("schemas." + Path(p).stem + "_pb2")
    assert mod.__file__.startswith(str(out)), mod.__file__
    for name, desc in mod.DESCRIPTOR.message_types_by_name.items():
        classes[desc.full_name] = getattr(mod, name)

import zenoh  # noqa: E402

cfg = zenoh.Config()
cfg.insert_json5("mode", '"client"')
cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
cfg.insert_json5("scouting/multicast/enabled", "false")
decoded, errors, lock = {}, [], threading.Lock()


def on_sample(s):
    enc = str(s.encoding)
    name = enc.split(";", 1)[1] if enc.startswith("application/protobuf;") else None
    topic = str(s.key_expr).split("/", 2)[2]
    try:
        if name and name.startswith("foxglove."):
            cls = getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name[9:]}_pb2"),
                          name[9:])
        else:
            cls = classes[name]
        msg = cls()
        msg.ParseFromString(s.payload.to_bytes())
        with lock:
            decoded[topic] = name
    except Exception as exc:
        with lock:
            errors.append(f"{topic}: {exc!r}")


session = zenoh.open(cfg)
sub = session.declare_subscriber("tdacm/acm1/**", on_sample)
time.sleep(3.0)
sub.undeclare()
session.close()
leaked = [m for m in ("tdacm", "services") if m in sys.modules]
print(json.dumps({"decoded": decoded, "errors": errors, "project_modules": leaked}))
