"""Who may publish what on the two-machine deploy: one table, from which the routers' access
control (``deploy/secure/*-router.json5``) and the certificate identities (``tdacm certs``) come.

Every service presents its own certificate; its common name is its instance name (the
``zenoh.identity`` setting, by default the service's name). Each router's ACL is default deny:
an identity may publish only its own topics, its own ``health/<identity>``, its own liveliness
token ``@live/<identity>``, the recovery caches of those (``<topic>/@adv/**``) and answer for
its own settings record (``@settings/<identity>``, services/runtime/provenance.py); every
authenticated identity may subscribe and receive. The router-to-router link is one subject
on each side, allowed what the identities on the far side may publish: the far router's own
ACL decides which of them sent it. So the aircraft router refuses ``safety/state`` from the
ground link and from every onboard identity but the supervisor's, and the ground may send only
the reference, the operator's commands and the e-stop (and mocap).

    tdacm certs acl aircraft > deploy/secure/aircraft-router.json5
    tdacm certs acl ground > deploy/secure/ground-router.json5

(tests/security/test_secure_link.py checks that the shipped files are these.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Literal

Side = Literal["aircraft", "ground"]
SIDES: tuple[Side, Side] = ("aircraft", "ground")
ROUTERS: dict[Side, str] = {"aircraft": "aircraft-router", "ground": "ground-router"}


@dataclass(frozen=True)
class Identity:
    """A certificate identity: where it joins and which topics (relative to ``tdacm/<robot>/``,
    Zenoh key expressions) it may publish besides its own health and liveliness."""

    name: str
    sides: tuple[Side, ...]
    publishes: tuple[str, ...]
    role: str


IDENTITIES: tuple[Identity, ...] = (
    Identity("safety", ("aircraft",), ("safety/state", "vehicle/cmd", "arm/cmd"),
             "the supervisor: the only voice of safety/state; vehicle/cmd and arm/cmd for its "
             "takeover (hold or retreat while the controller is gone)"),
    Identity("controller", ("aircraft",), ("vehicle/cmd", "arm/cmd", "controller/status"),
             "the only source of motion commands"),
    Identity("vehicle", ("aircraft",), ("vehicle/state",), "MAVLink to the autopilot"),
    Identity("tendons", ("aircraft",), ("arm/state",), "the ODrive tendon motors"),
    Identity("force", ("aircraft",), ("force/wrench",), "the ATI F/T sensor"),
    Identity("vision", ("aircraft",), ("vision/lines", "camera/image"), "camera -> lines"),
    Identity("sim", ("aircraft",),
             ("camera/image", "camera/info", "force/wrench", "mocap/pose", "vehicle/state",
              "arm/state", "sim/truth", "clock", "tf/frames"),
             "the simulator standing in for the hardware (tests, bench): the sensors' rights "
             "together; keep its key off a real aircraft"),
    Identity("frames", ("aircraft",), ("tf/frames",),
             "the transform tree from mocap + arm/state through the model (services/frames)"),
    Identity("mocap", ("ground",), ("mocap/pose",), "the Vicon stream"),
    Identity("reference", ("ground",), ("controller/reference",), "the task: s_d and f_dn"),
    Identity("operator", ("ground",), ("operator/cmd", "safety/estop"),
             "a ground operator: reset, start/stop, arm/disarm, land, e-stop"),
    Identity("groundlink", ("ground",), ("operator/heartbeat",),
             "the ground station's heartbeat, which the aircraft's supervisor requires"),
    Identity("recorder", SIDES, (), "reads everything (recovers from publishers' caches)"),
    Identity("recorder_aircraft", ("aircraft",), (),
             "the onboard flight recorder (deploy/aircraft.yaml, fsync per chunk): reads "
             "everything; its own name, so that its health and liveliness are not the ground "
             "recorder's"),
    Identity("viewer", ("ground",), (), "reads everything"),
    Identity("foxglove", ("ground",), ("operator/cmd", "safety/estop"),
             "the Foxglove bridge (docs/foxglove.md): reads everything; a panel may send the "
             "operator's two commands, and nothing else, under this identity"),
    Identity("observer", SIDES, (), "the read-only bus tools: tdacm topics, echo, health"),
    Identity("launcher", SIDES, (), "tdacm up: watches liveliness and controller/status"),
)

# key expressions every authenticated identity may subscribe to, query and receive. Zenoh's
# `**` does not match a chunk that starts with `@`, so the liveliness tokens and the
# advanced publishers' recovery keys are named explicitly.
EVERYTHING = ["tdacm/**", "tdacm/**/@adv/**", "tdacm/*/@live/**", "tdacm/*/@settings/**"]


def identity_names() -> tuple[str, ...]:
    """Every certificate ``tdacm certs generate`` issues: the services, tools and routers."""
    return (*(i.name for i in IDENTITIES), *ROUTERS.values())


def _topics(name: str, publishes: tuple[str, ...]) -> list[str]:
    return [*(f"tdacm/*/{t}" for t in publishes), f"tdacm/*/health/{name}"]


def _grant(rule_id: str, names: list[str], publishes: list[str]) -> list[dict[str, object]]:
    """Ingress rules: publish ``publishes`` (absolute key expressions), keep their recovery
    caches, declare the liveliness tokens of ``names`` and answer for their settings records."""
    caches = [f"{k}/@adv/**" for k in publishes]
    return [
        {"id": f"{rule_id}_publish", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "reply"], "key_exprs": publishes},
        {"id": f"{rule_id}_cache", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "reply", "declare_queryable", "liveliness_token"],
         "key_exprs": caches},
        {"id": f"{rule_id}_live", "permission": "allow", "flows": ["ingress"],
         "messages": ["liveliness_token"], "key_exprs": [f"tdacm/*/@live/{n}" for n in names]},
        {"id": f"{rule_id}_settings", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_queryable", "reply"],
         "key_exprs": [f"tdacm/*/@settings/{n}" for n in names]},
    ]


def acl(side: Side) -> dict[str, object]:
    """The access_control section of ``side``'s router."""
    other: Side = "ground" if side == "aircraft" else "aircraft"
    rules: list[dict[str, object]] = [
        {"id": "observe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query",
                      "query"], "key_exprs": EVERYTHING},
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "reply", "declare_queryable", "liveliness_token"],
         "key_exprs": EVERYTHING},
    ]
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    here = [i for i in IDENTITIES if side in i.sides]
    own: list[tuple[str, tuple[str, ...]]] = [(i.name, i.publishes) for i in here]
    for name, pubs in [*own, (ROUTERS[side], ())]:
        grants = _grant(name, [name], _topics(name, pubs))
        rules += grants
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append({"id": name, "subjects": [name],
                         "rules": ["observe", "deliver", *(g["id"] for g in grants)]})
    # the far router relays what its own identities may publish (its ACL checked who)
    far = [i for i in IDENTITIES if other in i.sides]
    far_names = [*(i.name for i in far), ROUTERS[other]]
    far_pubs: list[str] = []
    for i in far:
        far_pubs += [k for k in _topics(i.name, i.publishes) if k not in far_pubs]
    far_pubs.append(f"tdacm/*/health/{ROUTERS[other]}")
    link = f"{other}_link"
    grants = _grant(link, far_names, far_pubs)
    rules += grants
    subjects.append({"id": link, "cert_common_names": [ROUTERS[other]]})
    policies.append({"id": link, "subjects": [link],
                     "rules": ["observe", "deliver", *(g["id"] for g in grants)]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config(side: Side) -> str:
    """The JSON5 file of ``side``'s router (JSON, with a header saying where it comes from)."""
    head = (f"// The {side} router's access control: default deny, one certificate identity per\n"
            f"// service (services/cli/acl.py; regenerate: tdacm certs acl {side}).\n"
            f"// Endpoints and certificates come from the router's settings (zenoh.listen,\n"
            f"// zenoh.tls_dir, zenoh.identity={ROUTERS[side]}): see deploy/{side}.yaml.\n")
    a = acl(side)
    lines = [head + "{", "  access_control: {",
             f"    enabled: {json.dumps(a['enabled'])},",
             f"    default_permission: {json.dumps(a['default_permission'])},"]
    for section in ("rules", "subjects", "policies"):
        items = a[section]
        assert isinstance(items, list)
        lines.append(f"    {section}: [")
        lines += [f"      {json.dumps(item)}," for item in items]
        lines.append("    ],")
    lines += ["  },", "}"]
    return "\n".join(lines) + "\n"
