"""rmw_zenoh's naming on the Zenoh side (ROS 2 Jazzy and later): topic
key expressions, the graph's liveliness tokens, and the attachment every
sample carries. Facts from ros2/rmw_zenoh (``docs/design.md``,
``liveliness_utils.cpp``, ``attachment_helpers.cpp``); the code is ours,
and the tests check it with eclipse-zenoh and rosbags, not with itself.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from typing import Dict

#: Each message type the bridge speaks: its DDS-mangled name (what
#: rmw_zenoh puts in keys) and its RIHS01 type hash (ROS 2 Jazzy's
#: interface definitions; a wrong hash matches nothing, silently). The
#: hashes are checked against rosbags' ``hash_rihs01`` in the tests.
TYPES: Dict[str, tuple] = {
    "sensor_msgs/msg/JointState": (
        "sensor_msgs::msg::dds_::JointState_",
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    ),
    "geometry_msgs/msg/PoseStamped": (
        "geometry_msgs::msg::dds_::PoseStamped_",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ),
    "geometry_msgs/msg/WrenchStamped": (
        "geometry_msgs::msg::dds_::WrenchStamped_",
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
    ),
    "std_msgs/msg/String": (
        "std_msgs::msg::dds_::String_",
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    ),
}

#: The liveliness tokens' admin space.
ADMIN_SPACE = "@ros2_lv"

#: rmw_zenoh's QoS defaults, against which a token's QoS part is written:
#: reliable (1), transient local (1), keep last (1) with depth 42.
_DEFAULT_QOS = (1, 1, 1, 42)


def mangle(name: str) -> str:
    """A name as a key chunk: every ``/`` becomes ``%`` (``""`` stays empty)."""
    return name.replace("/", "%")


def topic_key(domain: int, fqn: str, type_name: str) -> str:
    """``<domain>/<topic without its leading slash>/<dds type>/<hash>``."""
    dds, rihs = TYPES[type_name]
    return f"{domain}/{fqn.strip('/')}/{dds}/{rihs}"


@dataclass(frozen=True)
class Qos:
    """The QoS a token announces: reliability (1 reliable, 2 best effort),
    durability (1 transient local, 2 volatile), history (1 keep last),
    depth."""

    reliability: int = 1
    durability: int = 2
    history: int = 1
    depth: int = 10

    def keyexpr(self) -> str:
        """rmw_zenoh's ``qos_to_keyexpr``: each field written only where it
        differs from rmw_zenoh's default; deadline, lifespan and
        liveliness at their defaults (empty)."""
        d_rel, d_dur, d_hist, d_depth = _DEFAULT_QOS

        def part(v: int, default: int) -> str:
            return "" if v == default else str(v)

        return (
            f"{part(self.reliability, d_rel)}:{part(self.durability, d_dur)}:"
            f"{part(self.history, d_hist)},{part(self.depth, d_depth)}:,:,:,,"
        )


class Graph:
    """The tokens of one ROS 2 node on a Zenoh session: the node's and one
    per publisher or subscription (entity ids counted from 1 after the
    node's)."""

    def __init__(self, domain: int, zid: str, namespace: str, node: str, node_id: int = 0) -> None:
        if not namespace.startswith("/"):
            raise ValueError(f"namespace {namespace!r}: accepted a name starting with '/'")
        self.domain = domain
        self.zid = zid
        self.namespace = namespace
        self.node = node
        self.node_id = node_id
        self._next = node_id + 1

    def _prefix(self, entity_id: int, kind: str) -> str:
        # The enclave is "/" (mangled "%"): rmw_zenoh allows no empty chunk.
        return (
            f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/%/"
            f"{mangle(self.namespace)}/{mangle(self.node)}"
        )

    def node_token(self) -> str:
        return self._prefix(self.node_id, "NN")

    def entity_token(self, kind: str, fqn: str, type_name: str, qos: Qos) -> str:
        """An ``MP`` (publisher) or ``MS`` (subscription) token for topic
        ``fqn``; each call takes the next entity id."""
        if kind not in ("MP", "MS"):
            raise ValueError(f"kind {kind!r}: accepted MP or MS")
        dds, rihs = TYPES[type_name]
        entity_id = self._next
        self._next += 1
        return f"{self._prefix(entity_id, kind)}/{mangle(fqn)}/{dds}/{rihs}/{qos.keyexpr()}"

    def fqn(self, topic: str) -> str:
        """The fully qualified name of ``topic`` in the node's namespace."""
        return f"{self.namespace.rstrip('/')}/{topic}"


def gid_of(token: str) -> bytes:
    """A publisher's 16-byte GID: a hash of its liveliness token, as
    rmw_zenoh derives it (it uses XXH3-128; the value names the
    publisher, nothing checks how it was made)."""
    return hashlib.blake2b(token.encode(), digest_size=16).digest()


_ATTACHMENT = struct.Struct("<qqB16s")


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The per-sample attachment: sequence number and source timestamp
    (int64 LE each), then the GID as a sequence (its length, 16, as one
    byte, then the bytes). rmw_zenoh drops a sample without it."""
    return _ATTACHMENT.pack(sequence_number, source_timestamp_ns, 16, gid)


def parse_attachment(raw: bytes) -> tuple:
    """(sequence number, source timestamp ns, gid) of an attachment;
    ValueError naming the field when it is not one."""
    if len(raw) != _ATTACHMENT.size:
        raise ValueError(f"attachment of {len(raw)} bytes: accepted {_ATTACHMENT.size} (seq, timestamp, gid)")
    seq, ts, n, gid = _ATTACHMENT.unpack(raw)
    if n != 16:
        raise ValueError(f"attachment gid length {n}: accepted 16")
    return seq, ts, gid
