"""How a ROS 2 robot's topics look on Zenoh (docs/ros2.md): the robot's topics that this stack
reads and drives, and the two layouts a robot can use, rmw_zenoh (the ROS 2 middleware on Zenoh)
and zenoh-bridge-ros2dds. Pure: key expressions, liveliness token keys, attachments; the CDR
itself is :mod:`common.ros2`'s.

rmw_zenoh (rmw_zenoh_cpp of Jazzy, 0.2.4 and later; its docs/design.md):
- data on ``<domain>/<topic>/<pkg>::msg::dds_::<Name>_/<type hash>``, the topic fully qualified
  without its leading slash, the hash ``RIHS01_<64 hex>`` (``TypeHashNotSupported`` on Humble);
- each sample with a 33-byte attachment: int64 sequence number (from 1), int64 source time (ns
  since the epoch), the GID's length (16, one byte) and the publisher's GID, all little endian;
  rmw_zenoh drops a sample without one;
- liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/
  <namespace>/<node>[/<topic>/<type>/<hash>/<qos>]``, every '/' inside a part written '%', the
  GID of an endpoint the XXH3-128 of its token's key (low 64 bits first, little endian).

zenoh-bridge-ros2dds: data on ``<prefix>/<topic without its leading slash>``, CDR, no attachment.

Importing this module is cheap (every sim's parameters name its modes); the typestores and the
hash load where a key or a GID is first made.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from common.messages import Image, JointState, JointTrajectory, LaserScan, Message, Twist

MODES = ("rmw_zenoh", "bridge")
DISTRIBUTIONS = ("jazzy", "humble")
LIVELINESS_PREFIX = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
# A publisher or subscription with rmw's default profile: reliable, volatile, keep last 10
# (every field equal to rmw_zenoh's own default is written empty).
QOS_DEFAULT = "::,10:,:,:,,"
# Sensor data (rmw_qos_profile_sensor_data): best effort, volatile, keep last 5.
QOS_SENSOR = "2::,5:,:,:,,"
GID_SIZE = 16
ATTACHMENT = struct.Struct("<qqB")  # sequence number, source time (ns), the GID's length
NO_HASH = "TypeHashNotSupported"  # Humble has no type hashes


@dataclass(frozen=True)
class RobotTopic:
    """One of the robot's topics: our topic (common.topics), its ROS name, its type, and whether
    it comes from the robot (a sensor) or goes to it (a command)."""

    name: str
    ros_name: str
    message_type: type[Message]
    from_robot: bool
    qos: str = QOS_DEFAULT

    @property
    def ros_type(self) -> str:
        from common import ros2  # rosbags' typestores: only where a key is made

        return ros2.ros2_type(self.message_type)


# A TIAGo's topics (PAL's names); each is a parameter of the gateway (``<name>_topic``).
ROBOT_TOPICS = (
    RobotTopic("scan", "/scan_raw", LaserScan, True),
    RobotTopic("image", "/xtion/rgb/image_raw", Image, True),
    RobotTopic("joint_states", "/joint_states", JointState, True),
    RobotTopic("cmd_vel", "/mobile_base_controller/cmd_vel", Twist, False),
    RobotTopic("head_command", "/head_controller/command", JointTrajectory, False),
)


def fully_qualified(namespace: str, topic: str) -> str:
    """The topic's fully qualified name under the robot's ``namespace`` ("" or "/": none), as
    rcl resolves a relative name; an absolute ``topic`` ("/scan_raw") is taken as relative to
    the namespace, as a robot launched in that namespace has it."""
    ns = namespace.strip("/")
    name = topic.strip("/")
    if not name:
        raise ValueError(f"topic {topic!r}: expected a name")
    return f"/{ns}/{name}" if ns else f"/{name}"


def dds_type_name(ros_type: str) -> str:
    """A type as rmw_zenoh names it: ``sensor_msgs::msg::dds_::LaserScan_``."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(ros_type: str, distribution: str = "jazzy") -> str:
    """The type hash in rmw_zenoh's keys: RIHS01 of the type's description (Jazzy and later),
    none on Humble."""
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution {distribution!r}: expected one of {DISTRIBUTIONS}")
    if distribution == "humble":
        return NO_HASH
    from common import ros2

    return ros2.TYPESTORE.hash_rihs01(ros_type)


def rmw_zenoh_key(domain_id: int, topic: str, ros_type: str, distribution: str = "jazzy") -> str:
    """The data key of fully qualified ``topic`` of ``ros_type``."""
    return (
        f"{domain_id}/{topic.strip('/')}/{dds_type_name(ros_type)}/"
        f"{type_hash(ros_type, distribution)}"
    )


def bridge_key(prefix: str, topic: str) -> str:
    """zenoh-bridge-ros2dds' key of ``topic`` with the bridge's namespace ``prefix``."""
    name = topic.strip("/")
    return f"{prefix.strip('/')}/{name}" if prefix.strip("/") else name


def mangle(name: str) -> str:
    """A name as a part of a liveliness key: every '/' written '%' ("/" alone: "%")."""
    return name.replace("/", "%")


@dataclass(frozen=True)
class RosNode:
    """A ROS 2 node as rmw_zenoh announces it: the session's Zenoh id, the node's id, where it
    lives. Its endpoints take ids after its own."""

    domain_id: int
    zid: str  # str(session.info.zid()): 32 lowercase hex digits
    node_id: int
    name: str
    namespace: str = "/"
    enclave: str = "/"
    distribution: str = "jazzy"

    def token(self) -> str:
        return "/".join(
            (
                LIVELINESS_PREFIX,
                str(self.domain_id),
                self.zid,
                str(self.node_id),
                str(self.node_id),
                NODE,
                mangle(self.enclave),
                mangle(self.namespace or "/"),
                self.name,
            )
        )

    def endpoint_token(
        self, entity_id: int, kind: str, topic: str, ros_type: str, qos: str = QOS_DEFAULT
    ) -> str:
        """The token of a publisher (``MP``) or subscription (``MS``) of fully qualified
        ``topic``."""
        if kind not in (PUBLISHER, SUBSCRIPTION):
            raise ValueError(f"endpoint kind {kind!r}: expected {PUBLISHER} or {SUBSCRIPTION}")
        return "/".join(
            (
                LIVELINESS_PREFIX,
                str(self.domain_id),
                self.zid,
                str(self.node_id),
                str(entity_id),
                kind,
                mangle(self.enclave),
                mangle(self.namespace or "/"),
                self.name,
                mangle(topic),
                dds_type_name(ros_type),
                type_hash(ros_type, self.distribution),
                qos,
            )
        )


def gid(token: str) -> bytes:
    """An endpoint's GID: XXH3-128 of its liveliness token's key, low 64 bits first, each half
    little endian (rmw_zenoh's ``Entity``)."""
    import xxhash

    return xxhash.xxh3_128(token.encode()).digest()[::-1]


def attachment(sequence_number: int, source_time_ns: int, publisher_gid: bytes) -> bytes:
    """The attachment of a sample rmw_zenoh publishes (33 bytes)."""
    if len(publisher_gid) != GID_SIZE:
        raise ValueError(f"GID: expected {GID_SIZE} bytes, got {len(publisher_gid)}")
    return ATTACHMENT.pack(sequence_number, source_time_ns, GID_SIZE) + publisher_gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source time in ns, GID) of an rmw_zenoh attachment; ValueError naming
    what is wrong for anything else."""
    size = ATTACHMENT.size + GID_SIZE
    if len(data) != size:
        raise ValueError(f"attachment: expected {size} bytes, got {len(data)}")
    sequence, source_ns, gid_size = ATTACHMENT.unpack_from(data)
    if gid_size != GID_SIZE:
        raise ValueError(f"attachment: expected a GID of {GID_SIZE} bytes, got length {gid_size}")
    return sequence, source_ns, bytes(data[ATTACHMENT.size :])


@dataclass(frozen=True)
class Layout:
    """Where a robot's topics are: rmw_zenoh's keys in ``domain_id`` (``namespace`` the robot's
    ROS namespace) or the bridge's under ``prefix``."""

    mode: str
    domain_id: int = 0
    namespace: str = ""
    prefix: str = ""
    distribution: str = "jazzy"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"ROS 2 mode {self.mode!r}: expected one of {', '.join(MODES)}")

    def topic(self, topic: RobotTopic, ros_name: str | None = None) -> str:
        return fully_qualified(self.namespace, ros_name or topic.ros_name)

    def key(self, topic: RobotTopic, ros_name: str | None = None) -> str:
        if self.mode == "bridge":
            return bridge_key(self.prefix, self.topic(topic, ros_name))
        return rmw_zenoh_key(
            self.domain_id, self.topic(topic, ros_name), topic.ros_type, self.distribution
        )
