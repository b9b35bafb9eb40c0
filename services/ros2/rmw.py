"""rmw_zenoh's wire format (ROS 2 Jazzy and later), so that ROS 2 nodes see our publishers.

Facts, each with where it was read (ros2/rmw_zenoh, ``docs/design.md`` at 2feea92b, and the
``rmw_zenoh_cpp/src/detail`` sources it names; docs/ros2.md has the same list):

- Data key: ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``; the name without
  its leading and trailing '/', the type name the DDS one (``std_msgs::msg::dds_::String_``), the
  hash REP-2016's ``RIHS01_<64 hex>`` (design.md, "Topic and Service name mapping to Zenoh key
  expressions"; ``TopicInfo`` in liveliness_utils.cpp strips the slashes).
- Payload: CDR with its 4-byte encapsulation header (design.md, "Serialization").
- Attachment on every put: int64 sequence number, int64 source timestamp (ns since the UNIX
  epoch), one byte of GID length (16), the 16 GID bytes, all little-endian (design.md,
  "Publishers"; ``AttachmentData::serialize_to_zbytes`` writes them with
  ``zenoh::ext::Serializer``, whose ``std::array`` is a LEB128 length then the bytes). A
  publisher numbers its samples from 1 and stamps them with the system clock
  (rmw_publisher_data.cpp).
- Liveliness tokens (design.md, "Graph Cache"): a node
  ``@ros2_lv/<domain>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name>``;
  a publisher the same with its own ``<entity_id>`` and ``MP``, then
  ``/<qualified_name>/<type_name>/<type_hash>/<qos>``; enclave, namespace and topic name
  "mangled" ('/' -> '%', so the root namespace and enclave are ``%``).
- QoS chunk (``qos_to_keyexpr``): ``rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:lv,lv_s,lv_ns``,
  each field empty where it equals rmw_zenoh's default (reliable, volatile, keep last, depth 42,
  infinite durations, automatic liveliness: qos.cpp); so ``::,10:,:,:,,`` is reliable, volatile,
  keep last 10.
- An entity's GID: XXH3-128 of its liveliness key expression, its low 64 bits then its high 64
  bits, each in host (little-endian) order (``Entity::Entity``).
- A publisher of rmw_zenoh is a Zenoh (advanced) publisher with congestion control DROP, and
  reliable only for RELIABLE QoS; a VOLATILE one needs no cache (rmw_publisher_data.cpp).

The session id is ``zid.to_string()``, the Display of the Zenoh id, which Python's ``str(zid)``
prints too. The format above is rmw_zenoh's on Zenoh 1.x (zenoh-cpp); an older snapshot (Oct
2024, zenoh-c 0.11) had a key/value attachment and a shorter token. Not checked here against a
running ROS 2 install (this machine has none): the tests check the documented strings.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import xxhash
import zenoh
import zenoh.ext

ADMIN_SPACE = "@ros2_lv"
SLASH_REPLACEMENT = "%"
NODE = "NN"
PUBLISHER = "MP"

# rmw_qos_*_policy_e values (rmw/types.h) and rmw_zenoh's defaults (qos.cpp)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
DEFAULT_DEPTH = 42


def mangle(name: str) -> str:
    """A ROS name as one key-expression chunk: every '/' becomes '%' (``mangle_name``)."""
    return name.replace("/", SLASH_REPLACEMENT)


def dds_type_name(ros_type: str) -> str:
    """``geometry_msgs/msg/WrenchStamped`` -> ``geometry_msgs::msg::dds_::WrenchStamped_``."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@dataclass(frozen=True)
class Qos:
    """The QoS a publisher announces; deadline, lifespan and liveliness stay rmw_zenoh's default
    (infinite, automatic)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def keyexpr(self) -> str:
        """``qos_to_keyexpr``: ``rel:dur:hist,depth:deadline:lifespan:liveliness``, each field
        left empty where it equals rmw_zenoh's default (reliable, volatile, keep last 42)."""

        def part(value: int, default: int) -> str:
            return "" if value == default else str(value)

        return (
            f"{part(self.reliability, RELIABLE)}:{part(self.durability, VOLATILE)}:"
            f"{part(self.history, KEEP_LAST)},{part(self.depth, DEFAULT_DEPTH)}:,:,:,,"
        )


@dataclass(frozen=True)
class Node:
    """A ROS node as rmw_zenoh names it: domain, session id, node id, namespace, name."""

    domain_id: int
    zid: str
    node_id: int
    namespace: str = "/"
    name: str = "tdacm_bridge"
    enclave: str = "/"

    def _prefix(self, entity_id: int, kind: str) -> str:
        return "/".join(
            [
                ADMIN_SPACE,
                str(self.domain_id),
                self.zid,
                str(self.node_id),
                str(entity_id),
                kind,
                mangle(self.enclave),
                mangle(self.namespace),
                mangle(self.name),
            ]
        )

    def token(self) -> str:
        """The node's liveliness key expression (its entity id is its node id)."""
        return self._prefix(self.node_id, NODE)

    def publisher_token(self, entity_id: int, topic: str, ros_type: str, type_hash: str, qos: Qos) -> str:
        """A publisher's liveliness key expression; `topic` fully qualified (``/tf``)."""
        return "/".join(
            [
                self._prefix(entity_id, PUBLISHER),
                mangle(topic),
                mangle(dds_type_name(ros_type)),
                mangle(type_hash),
                qos.keyexpr(),
            ]
        )


def topic_keyexpr(domain_id: int, topic: str, ros_type: str, type_hash: str) -> str:
    """The data key expression of a topic (``TopicInfo``: its name without the slashes at its
    ends)."""
    return f"{domain_id}/{topic.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"


def gid(liveliness_keyexpr: str) -> bytes:
    """16-byte GID of an entity: XXH3-128 of its token, (low64, high64) little-endian."""
    return int(xxhash.xxh3_128_intdigest(liveliness_keyexpr.encode())).to_bytes(16, "little")


def attachment(seq: int, source_timestamp_ns: int, source_gid: bytes) -> bytes:
    """The attachment rmw_zenoh's subscriber parses (``AttachmentData``), Zenoh-serialised."""
    if len(source_gid) != 16:
        raise ValueError(f"a GID has 16 bytes, got {len(source_gid)}")
    z = zenoh.ext.z_serialize((zenoh.ext.Int64(seq), zenoh.ext.Int64(source_timestamp_ns), source_gid))
    return bytes(z.to_bytes())


class RosPublisher:
    """One ROS 2 publisher on a Zenoh session: its data key, its liveliness token, its sequence
    numbers and GID. ``put(cdr)`` publishes one CDR-serialised message."""

    def __init__(
        self,
        session: zenoh.Session,
        node: Node,
        entity_id: int,
        topic: str,
        ros_type: str,
        type_hash: str,
        qos: Qos | None = None,
    ) -> None:
        qos = qos or Qos()
        self.topic, self.ros_type, self.type_hash = topic, ros_type, type_hash
        self.key = topic_keyexpr(node.domain_id, topic, ros_type, type_hash)
        self.token_key = node.publisher_token(entity_id, topic, ros_type, type_hash, qos)
        self.gid = gid(self.token_key)
        self.seq = 0
        self._pub: Any = session.declare_publisher(
            self.key,
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE
            if qos.reliability == RELIABLE
            else zenoh.Reliability.BEST_EFFORT,
        )
        self._token: Any = session.liveliness().declare_token(self.token_key)

    def put(self, cdr: bytes | memoryview) -> None:
        # rmw_zenoh numbers a publisher's samples from 1 and stamps them with the system time
        self.seq += 1
        self._pub.put(bytes(cdr), attachment=attachment(self.seq, time.time_ns(), self.gid))

    def close(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class RosNode:
    """A ROS 2 node's liveliness token plus its publishers (ids from 1, the node being 0)."""

    def __init__(
        self, session: zenoh.Session, domain_id: int, namespace: str, name: str, node_id: int = 0
    ) -> None:
        self.session = session
        self.node = Node(domain_id, str(session.info.zid()), node_id, namespace, name)
        self._token: Any = session.liveliness().declare_token(self.node.token())
        self.publishers: dict[str, RosPublisher] = {}
        self._next_id = node_id + 1

    def publisher(self, topic: str, ros_type: str, type_hash: str, qos: Qos | None = None) -> RosPublisher:
        if topic not in self.publishers:
            self.publishers[topic] = RosPublisher(
                self.session, self.node, self._next_id, topic, ros_type, type_hash, qos
            )
            self._next_id += 1
        return self.publishers[topic]

    def close(self) -> None:
        for p in self.publishers.values():
            p.close()
        self._token.undeclare()
