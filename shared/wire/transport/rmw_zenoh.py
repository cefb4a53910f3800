"""A ROS 2 publisher as rmw_zenoh makes one, on a handmap Zenoh session: no ROS installation, no bridge process.

ROS 2 graphs on rmw_zenoh (Tier 1 since Kilted) speak Zenoh. ros2/rmw_zenoh's docs/design.md says what one of
its publishers is, and this module builds exactly that (the field formats as rmw_zenoh_cpp's liveliness_utils.cpp
and attachment_helpers.cpp write them):

- the data key `<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>`, the topic name without its leading
  and trailing '/', the type as DDS names it (`sensor_msgs::msg::dds_::JointState_`), the type hash REP-2016's
  `RIHS01_<sha256 hex>`;
- each message put there with its CDR bytes as payload and an attachment of the sequence number (int64 LE, from
  1), the source timestamp (int64 LE, ns since the epoch), the GID's length (one byte, 16) and the GID (16 bytes);
- liveliness tokens for its node (`NN`) and for itself (`MP`):
  `@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name>` and
  `@ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/MP/<enclave>/<namespace>/<node_name>/<topic>/<type_name>/
  <type_hash>/<qos>`, names mangled ('/' → '%'), the QoS in rmw_zenoh's compact form (fields equal to rmw_zenoh's
  defaults left empty);
- the GID, as rmw_zenoh derives it: the XXH3 128-bit hash of the entity's liveliness key, low 64 bits first, each
  little endian.

So an rmw_zenoh node on the same Zenoh network (connected to the same router) discovers the publisher in its graph
(`ros2 topic list`) and takes its messages as its own.
"""

from __future__ import annotations

import re
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

import xxhash
import zenoh

from shared.core.errors import ParameterError

ADMIN_SPACE = "@ros2_lv"  # the liveliness tokens' hermetic namespace
NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT = "NN", "MP", "MS", "SS", "SC"  # entity kinds
ENTITY_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT)
GID_SIZE = 16  # [bytes] RMW_GID_STORAGE_SIZE
ATTACHMENT = struct.Struct(f"<qqB{GID_SIZE}s")  # sequence number, source timestamp [ns], GID length, GID

# sensor_msgs/msg/JointState: the name rmw_zenoh gives its type, and its type hash as rclpy reports it in Kilted
# (a publisher's `get_publishers_info_by_topic(...).topic_type_hash`; tests/test_rmw_zenoh.py asks rclpy).
JOINT_STATE_TYPE = "sensor_msgs::msg::dds_::JointState_"
JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"

# rmw's QoS enums (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2

_TYPE_NAME = re.compile(r"^(\w+)/(msg|srv)/(\w+)$")


def dds_type_name(ros_type: str) -> str:
    """`pkg/msg/Type` as DDS names it, and rmw_zenoh after it: `pkg::msg::dds_::Type_`."""
    match = _TYPE_NAME.match(ros_type)
    if match is None:
        raise ParameterError(f"ROS type {ros_type!r}: expected PACKAGE/msg/TYPE, e.g. sensor_msgs/msg/JointState")
    package, kind, name = match.groups()
    return f"{package}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """A name as a single key chunk: each '/' replaced by '%'."""
    return name.replace("/", "%")


def _strip_slashes(name: str) -> str:
    """rmw_zenoh's strip_slashes: one leading and one trailing '/' removed."""
    start = 1 if name.startswith("/") else 0
    end = len(name) - 1 if name.endswith("/") else len(name)
    return name[start:end]


def topic_key(domain_id: int, topic: str, type_name: str, type_hash: str) -> str:
    """The key a topic's messages are put on: `<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>`."""
    return f"{domain_id}/{_strip_slashes(topic)}/{type_name}/{type_hash}"


@dataclass(frozen=True)
class QoS:
    """The QoS a liveliness token declares (rmw enums). rmw_zenoh's defaults: reliable, volatile, keep last 42;
    deadline, lifespan and liveliness lease infinite, liveliness automatic (always so here)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42

    def key(self) -> str:
        """rmw_zenoh's qos_to_keyexpr: `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan
        s>,<ns>:<liveliness>,<lease s>,<ns>`, each field left empty where it equals the default."""
        default = QoS()

        def field(value: int, default_value: int) -> str:
            return "" if value == default_value else str(value)

        reliability = field(self.reliability, default.reliability)
        durability = field(self.durability, default.durability)
        history = f"{field(self.history, default.history)},{field(self.depth, default.depth)}"
        return f"{reliability}:{durability}:{history}:,:,:,,"


def node_token(
    domain_id: int, session_id: str, node_id: int, namespace: str, node_name: str, enclave: str = "/"
) -> str:
    """A node's liveliness key: `@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<mangled enclave>/
    <mangled namespace>/<node_name>` (an unset enclave or namespace is '/', mangled '%')."""
    chunks = (ADMIN_SPACE, str(domain_id), session_id, str(node_id), str(node_id), NODE)
    return "/".join((*chunks, *_node_chunks(enclave, namespace, node_name)))


def entity_token(
    kind: str,
    domain_id: int,
    session_id: str,
    node_id: int,
    entity_id: int,
    namespace: str,
    node_name: str,
    topic: str,
    type_name: str,
    type_hash: str,
    qos: QoS,
    enclave: str = "/",
) -> str:
    """A publisher's, subscription's, service's or client's liveliness key: `@ros2_lv/<domain_id>/<session_id>/
    <node_id>/<entity_id>/<kind>/<mangled enclave>/<mangled namespace>/<node_name>/<mangled topic>/<type_name>/
    <type_hash>/<qos>`."""
    if kind not in ENTITY_KINDS or kind == NODE:
        raise ParameterError(f"entity kind {kind!r}: expected one of {', '.join(ENTITY_KINDS[1:])}")
    chunks = (ADMIN_SPACE, str(domain_id), session_id, str(node_id), str(entity_id), kind)
    topic_chunks = (mangle(topic), mangle(type_name), mangle(type_hash), qos.key())
    return "/".join((*chunks, *_node_chunks(enclave, namespace, node_name), *topic_chunks))


def _node_chunks(enclave: str, namespace: str, node_name: str) -> tuple[str, str, str]:
    for what, value in (("enclave", enclave), ("namespace", namespace), ("node name", node_name)):
        if not value:  # rmw_zenoh ends a key at its first empty part: '/' is the unset enclave and namespace
            raise ParameterError(f"rmw_zenoh {what}: empty (an unset one is '/')")
    return mangle(enclave), mangle(namespace), mangle(node_name)


def entity_gid(token: str) -> bytes:
    """The GID rmw_zenoh gives the entity whose liveliness key is `token`: XXH3-128 of the key, the low 64 bits
    then the high 64, each little endian (the hash's 128-bit value, little endian)."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """A message's attachment: sequence number (int64), source timestamp [ns since the epoch] (int64), the GID's
    length (one byte) and the GID, little endian."""
    if len(gid) != GID_SIZE:
        raise ParameterError(f"GID of {len(gid)} bytes: expected {GID_SIZE}")
    return ATTACHMENT.pack(sequence_number, source_timestamp_ns, GID_SIZE, gid)


@dataclass(frozen=True)
class Attachment:
    sequence_number: int
    source_timestamp_ns: int  # [ns] since the epoch
    gid: bytes


def parse_attachment(data: bytes) -> Attachment:
    """A message's attachment read back (a subscriber's side); a ParameterError names what is wrong."""
    if len(data) != ATTACHMENT.size:
        raise ParameterError(f"rmw_zenoh attachment of {len(data)} bytes: expected {ATTACHMENT.size}")
    seq, stamp, size, gid = ATTACHMENT.unpack(data)
    if size != GID_SIZE:
        raise ParameterError(f"rmw_zenoh attachment: GID length {size}, expected {GID_SIZE}")
    return Attachment(seq, stamp, gid)


@dataclass(frozen=True)
class PublisherSpec:
    """What a publisher is in the ROS graph: `topic` (fully qualified), its type's DDS name and hash, the node
    that owns it (`node_name` in `namespace`), the ROS domain. `node_id` and `entity_id` number the node within
    the Zenoh session and the publisher within the node (rmw_zenoh counts both from one counter per context)."""

    topic: str
    type_name: str
    type_hash: str
    node_name: str
    namespace: str = "/"
    domain_id: int = 0
    qos: QoS = QoS()
    node_id: int = 0
    entity_id: int = 1
    enclave: str = "/"


class RmwZenohPublisher:
    """One ROS 2 publisher on `session`: its node's and its own liveliness tokens (declared here, undeclared at
    `undeclare` or when the session closes), a Zenoh publisher on the topic's key, and `put(cdr)` sending a
    message with its attachment. Reliable, dropped rather than blocking when congested (rmw_zenoh's choice for
    keep-last), express (sent at once, not batched: this is the command path)."""

    def __init__(self, session: zenoh.Session, spec: PublisherSpec, clock: Callable[[], int] = time.time_ns):
        self.spec, self.clock = spec, clock
        zid = str(session.info.zid())
        self.node_token = node_token(spec.domain_id, zid, spec.node_id, spec.namespace, spec.node_name, spec.enclave)
        self.token = entity_token(
            PUBLISHER,
            spec.domain_id,
            zid,
            spec.node_id,
            spec.entity_id,
            spec.namespace,
            spec.node_name,
            spec.topic,
            spec.type_name,
            spec.type_hash,
            spec.qos,
            spec.enclave,
        )
        self.gid = entity_gid(self.token)
        self.key = topic_key(spec.domain_id, spec.topic, spec.type_name, spec.type_hash)
        self._pub = session.declare_publisher(
            self.key,
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE,
            express=True,
        )
        liveliness = session.liveliness()
        self._tokens = [liveliness.declare_token(self.node_token), liveliness.declare_token(self.token)]
        self.seq = 0  # messages put (the last one's sequence number)

    def put(self, cdr: bytes) -> None:
        """Send one message (its CDR bytes, encapsulation header included), stamped now."""
        self.seq += 1
        self._pub.put(cdr, attachment=ATTACHMENT.pack(self.seq, self.clock(), GID_SIZE, self.gid))

    def undeclare(self) -> None:
        for token in self._tokens:
            token.undeclare()
        self._pub.undeclare()
