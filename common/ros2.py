"""Our messages as ROS 2 messages, and ROS 2 messages as CDR bytes (docs/recording.md): the one
serialisation layer that the recorder (MCAP bags) and a ROS 2 gateway share.

The ROS 2 types are those of :data:`DISTRIBUTION`, from rosbags' typestore (no ROS installed).
Where ROS 2 has no counterpart (the clock's tick and sensor flags, the detector's verdict, the
mixer's status, the sim's truth) the type is ours, in package :data:`PACKAGE`, defined once in
``common/msg/*.msg`` and registered in the same typestore, so its schema travels in a bag like
any other.

Two things of the ROS 2 forms are not ours, and say so in their docstrings:
- a field narrower than ours rounds to it: a LaserScan's float32 angles and limits, the float32
  data of a Float32MultiArray, a Marker's float32 colour;
- Twist, Int32 and Float32MultiArray have no header in ROS 2: the stamp travels beside them (a
  bag's log time, a gateway's attachment), and :func:`from_ros2` takes the header it had.
The exact message is its msgpack payload, which a recording keeps beside (``Payload.msg``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from common.messages import (
    Clock,
    Float32MultiArray,
    Header,
    Image,
    Int32,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    LaserScan,
    Marker,
    Message,
    MessageError,
    MixStatus,
    PointCloud,
    SimTruth,
    TagDetection,
    Time,
    Twist,
    Vector3,
)

DISTRIBUTION = "jazzy"
PACKAGE = "reactive_nav_msgs"
MSG_DIR = Path(__file__).with_name("msg")
PAYLOAD_TYPE = f"{PACKAGE}/msg/Payload"  # a sample's msgpack payload and its key
POINT_FIELD_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32
XYZ = ("x", "y", "z")


def _typestore() -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    ours: dict[str, Any] = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        ours.update(get_types_from_msg(path.read_text(), f"{PACKAGE}/msg/{path.stem}"))
    store.register(ours)
    return store


TYPESTORE = _typestore()


def blank(ros_type: str) -> Any:
    """A ROS 2 message of ``ros_type`` with every field zero, empty or blank (as a ROS 2
    constructor gives it): the base that a conversion fills in."""
    cls = TYPESTORE.types[ros_type]
    _, fields = TYPESTORE.fielddefs[ros_type]
    return cls(**{name: _blank_field(desc) for name, desc in fields})


def _blank_field(desc: tuple) -> Any:
    kind, detail = desc
    if kind.name == "NAME":
        return blank(detail)
    if kind.name == "BASE":
        return _zero(detail[0])
    (element_kind, element), length = detail
    if element_kind.name == "BASE" and element[0] not in ("string", "bool"):
        return np.zeros(length if kind.name == "ARRAY" else 0, _NUMPY[element[0]])
    return [_blank_field((element_kind, element)) for _ in range(length)]


_NUMPY = {
    "float32": np.float32,
    "float64": np.float64,
    "int8": np.int8,
    "uint8": np.uint8,
    "byte": np.uint8,
    "char": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
}


def _zero(base: str) -> Any:
    if base == "string":
        return ""
    if base == "bool":
        return False
    return 0.0 if base.startswith("float") else 0


def make(ros_type: str, **fields: Any) -> Any:
    """A ROS 2 message of ``ros_type`` with ``fields`` and the rest blank (as :func:`blank`);
    only the missing fields are built, since this runs for every message recorded or sent."""
    cls = TYPESTORE.types[ros_type]
    _, defs = TYPESTORE.fielddefs[ros_type]
    unknown = fields.keys() - {name for name, _ in defs}
    if unknown:
        raise TypeError(f"{ros_type} has no field {', '.join(sorted(unknown))}")
    return cls(
        **{name: fields[name] if name in fields else _blank_field(desc) for name, desc in defs}
    )


# --- the pieces ------------------------------------------------------------------------------


def _time(time: Time, ros_type: str = "builtin_interfaces/msg/Time") -> Any:
    return TYPESTORE.types[ros_type](sec=time.sec, nanosec=time.nanosec)


def _time_back(ros: Any) -> Time:
    return Time(int(ros.sec), int(ros.nanosec))


def ros_header(header: Header) -> Any:
    return TYPESTORE.types["std_msgs/msg/Header"](
        stamp=_time(header.stamp), frame_id=header.frame_id
    )


def _header_back(ros: Any) -> Header:
    return Header(_time_back(ros.stamp), ros.frame_id)


def _vector(vector: Vector3, ros_type: str = "geometry_msgs/msg/Vector3") -> Any:
    return TYPESTORE.types[ros_type](x=vector.x, y=vector.y, z=vector.z)


def _vector_back(ros: Any) -> Vector3:
    return Vector3(float(ros.x), float(ros.y), float(ros.z))


def _floats(values: Any) -> list[float]:
    return [float(v) for v in values]


# --- one conversion per message type ---------------------------------------------------------


@dataclass(frozen=True)
class Conversion:
    """One of our message types and its ROS 2 form. ``from_ros`` takes the header the message
    had, for ROS 2 types that carry none (``has_header`` False)."""

    ros_type: str
    to_ros: Callable[[Any], Any]
    from_ros: Callable[[Any, Header], Message]
    has_header: bool = True


def _laser_scan(m: LaserScan) -> Any:
    return make(
        "sensor_msgs/msg/LaserScan",
        header=ros_header(m.header),
        angle_min=m.angle_min,
        angle_max=m.angle_max,
        angle_increment=m.angle_increment,
        time_increment=m.time_increment,
        scan_time=m.scan_time,
        range_min=m.range_min,
        range_max=m.range_max,
        ranges=np.asarray(m.ranges, np.float32),
        intensities=np.asarray(m.intensities, np.float32),
    )


def _laser_scan_back(r: Any, _: Header) -> LaserScan:
    return LaserScan(
        _header_back(r.header),
        float(r.angle_min),
        float(r.angle_max),
        float(r.angle_increment),
        float(r.time_increment),
        float(r.scan_time),
        float(r.range_min),
        float(r.range_max),
        np.asarray(r.ranges, np.float32),
        np.asarray(r.intensities, np.float32),
    )


def _image(m: Image) -> Any:
    return make(
        "sensor_msgs/msg/Image",
        header=ros_header(m.header),
        height=m.height,
        width=m.width,
        encoding=m.encoding,
        is_bigendian=m.is_bigendian,
        step=m.step,
        data=np.frombuffer(m.data, np.uint8),
    )


def _image_back(r: Any, _: Header) -> Image:
    return Image(
        _header_back(r.header),
        int(r.height),
        int(r.width),
        r.encoding,
        int(r.is_bigendian),
        int(r.step),
        np.asarray(r.data, np.uint8).tobytes(),
    )


def _joint_state(m: JointState) -> Any:
    return make(
        "sensor_msgs/msg/JointState",
        header=ros_header(m.header),
        name=list(m.name),
        position=np.asarray(m.position, np.float64),
        velocity=np.asarray(m.velocity, np.float64),
        effort=np.asarray(m.effort, np.float64),
    )


def _joint_state_back(r: Any, _: Header) -> JointState:
    return JointState(
        _header_back(r.header),
        list(r.name),
        _floats(r.position),
        _floats(r.velocity),
        _floats(r.effort),
    )


def _point_cloud(m: PointCloud) -> Any:
    """An unorganised sensor_msgs/PointCloud2 of float32 x, y, z (12 bytes a point)."""
    field = TYPESTORE.types["sensor_msgs/msg/PointField"]
    points = np.ascontiguousarray(m.points, "<f4").reshape(-1, 3)
    return make(
        "sensor_msgs/msg/PointCloud2",
        header=ros_header(m.header),
        height=1,
        width=len(points),
        fields=[
            field(name=axis, offset=4 * i, datatype=POINT_FIELD_FLOAT32, count=1)
            for i, axis in enumerate(XYZ)
        ],
        is_bigendian=False,
        point_step=12,
        row_step=12 * len(points),
        data=np.frombuffer(points.tobytes(), np.uint8),
        is_dense=True,
    )


def _point_cloud_back(r: Any, _: Header) -> PointCloud:
    layout = [(f.name, f.offset, f.datatype, f.count) for f in r.fields]
    expected = [(axis, 4 * i, POINT_FIELD_FLOAT32, 1) for i, axis in enumerate(XYZ)]
    if layout != expected or r.point_step != 12 or r.is_bigendian:
        raise ValueError(
            f"PointCloud2: expected little-endian float32 x, y, z in 12 bytes, got {layout} "
            f"in {r.point_step} bytes"
        )
    data = np.asarray(r.data, np.uint8).tobytes()
    points = np.frombuffer(data, "<f4").reshape(-1, 3).astype(np.float32)
    return PointCloud(_header_back(r.header), points)


def _twist(m: Twist) -> Any:
    return TYPESTORE.types["geometry_msgs/msg/Twist"](
        linear=_vector(m.linear), angular=_vector(m.angular)
    )


def _twist_back(r: Any, header: Header) -> Twist:
    return Twist(header, _vector_back(r.linear), _vector_back(r.angular))


def _joint_trajectory(m: JointTrajectory) -> Any:
    return make(
        "trajectory_msgs/msg/JointTrajectory",
        header=ros_header(m.header),
        joint_names=list(m.joint_names),
        points=[
            make(
                "trajectory_msgs/msg/JointTrajectoryPoint",
                positions=np.asarray(p.positions, np.float64),
                velocities=np.asarray(p.velocities, np.float64),
                time_from_start=_time(p.time_from_start, "builtin_interfaces/msg/Duration"),
            )
            for p in m.points
        ],
    )


def _joint_trajectory_back(r: Any, _: Header) -> JointTrajectory:
    return JointTrajectory(
        _header_back(r.header),
        list(r.joint_names),
        [
            JointTrajectoryPoint(
                _floats(p.positions), _floats(p.velocities), _time_back(p.time_from_start)
            )
            for p in r.points
        ],
    )


def _float32_multi_array(m: Float32MultiArray) -> Any:
    """std_msgs/Float32MultiArray: the data as float32, as the type says; no layout (1-D)."""
    return make("std_msgs/msg/Float32MultiArray", data=np.asarray(m.data, np.float32))


def _float32_multi_array_back(r: Any, header: Header) -> Float32MultiArray:
    return Float32MultiArray(header, _floats(r.data))


def _int32(m: Int32) -> Any:
    return TYPESTORE.types["std_msgs/msg/Int32"](data=m.data)


def _int32_back(r: Any, header: Header) -> Int32:
    return Int32(header, int(r.data))


def _marker(m: Marker) -> Any:
    """visualization_msgs/Marker at ``position`` with the identity orientation; the colour is
    float32 RGBA, as std_msgs/ColorRGBA is."""
    pose = make(
        "geometry_msgs/msg/Pose",
        position=_vector(m.position, "geometry_msgs/msg/Point"),
        orientation=TYPESTORE.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    r, g, b, a = m.color
    return make(
        "visualization_msgs/msg/Marker",
        header=ros_header(m.header),
        ns=m.ns,
        id=m.id,
        type=m.type,
        action=m.action,
        pose=pose,
        scale=_vector(m.scale),
        color=TYPESTORE.types["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a),
    )


def _marker_back(r: Any, _: Header) -> Marker:
    c = r.color
    return Marker(
        _header_back(r.header),
        r.ns,
        int(r.id),
        int(r.type),
        int(r.action),
        _vector_back(r.pose.position),
        _vector_back(r.scale),
        (float(c.r), float(c.g), float(c.b), float(c.a)),
    )


def _ours(message_type: type[Message]) -> Conversion:
    """A type of ours: every field as it is, the header's and times' through their ROS forms."""
    ros_type = f"{PACKAGE}/msg/{message_type.__name__}"
    kinds = {f.name: str(f.type) for f in dataclasses.fields(message_type)}

    def to_ros(m: Message) -> Any:
        values = {}
        for name, kind in kinds.items():
            value = getattr(m, name)
            if kind == "Header":
                value = ros_header(value)
            elif kind == "Time":
                value = _time(value)
            elif kind == "list[float]":
                value = np.asarray(value, np.float64)
            values[name] = value
        return make(ros_type, **values)

    def from_ros(r: Any, _: Header) -> Message:
        values = {}
        for name, kind in kinds.items():
            value = getattr(r, name)
            if kind == "Header":
                value = _header_back(value)
            elif kind == "Time":
                value = _time_back(value)
            elif kind == "list[float]":
                value = _floats(value)
            elif kind == "list[str]":
                value = list(value)
            elif isinstance(value, np.generic):
                value = value.item()
            values[name] = value
        return message_type(**values)

    return Conversion(ros_type, to_ros, from_ros)


CONVERSIONS: dict[type[Message], Conversion] = {
    LaserScan: Conversion("sensor_msgs/msg/LaserScan", _laser_scan, _laser_scan_back),
    Image: Conversion("sensor_msgs/msg/Image", _image, _image_back),
    JointState: Conversion("sensor_msgs/msg/JointState", _joint_state, _joint_state_back),
    PointCloud: Conversion("sensor_msgs/msg/PointCloud2", _point_cloud, _point_cloud_back),
    Twist: Conversion("geometry_msgs/msg/Twist", _twist, _twist_back, has_header=False),
    JointTrajectory: Conversion(
        "trajectory_msgs/msg/JointTrajectory", _joint_trajectory, _joint_trajectory_back
    ),
    Float32MultiArray: Conversion(
        "std_msgs/msg/Float32MultiArray",
        _float32_multi_array,
        _float32_multi_array_back,
        has_header=False,
    ),
    Int32: Conversion("std_msgs/msg/Int32", _int32, _int32_back, has_header=False),
    Marker: Conversion("visualization_msgs/msg/Marker", _marker, _marker_back),
    TagDetection: _ours(TagDetection),
    MixStatus: _ours(MixStatus),
    SimTruth: _ours(SimTruth),
    Clock: _ours(Clock),
}


def conversion(message_type: type[Message]) -> Conversion:
    try:
        return CONVERSIONS[message_type]
    except KeyError:
        raise KeyError(f"{message_type.__name__} has no ROS 2 form") from None


def ros2_type(message_type: type[Message]) -> str:
    """The ROS 2 type name of ``message_type`` (``sensor_msgs/msg/LaserScan``)."""
    return conversion(message_type).ros_type


def to_ros2(message: Message) -> Any:
    return conversion(type(message)).to_ros(message)


def from_ros2(ros: Any, message_type: type[Message], header: Header | None = None) -> Message:
    """``ros`` as ``message_type``; ``header`` is the one it had where its ROS 2 type carries
    none (the default: a zero stamp and no frame)."""
    return conversion(message_type).from_ros(ros, header or Header())


def serialize(message: Message) -> bytes:
    """``message``'s ROS 2 form as CDR (little endian, with its encapsulation header)."""
    ros_type = ros2_type(type(message))
    return bytes(TYPESTORE.serialize_cdr(to_ros2(message), ros_type))


def deserialize(
    data: bytes | memoryview, message_type: type[Message], header: Header | None = None
) -> Message:
    """CDR bytes of ``message_type``'s ROS 2 form back to ``message_type``; MessageError for
    bytes that are not one (as our msgpack decoders raise: the one error a decoder raises)."""
    ros_type = ros2_type(message_type)
    try:
        return from_ros2(TYPESTORE.deserialize_cdr(bytes(data), ros_type), message_type, header)
    except Exception as exc:  # rosbags raises SerdeError, and numpy and struct their own
        raise MessageError(
            message_type.__name__, "", f"not a CDR {ros_type} ({type(exc).__name__}: {exc})"
        ) from exc


def payload_cdr(key: str, payload: bytes) -> bytes:
    """A sample's key and exact payload as a :data:`PAYLOAD_TYPE` message's CDR bytes."""
    message = TYPESTORE.types[PAYLOAD_TYPE](key=key, payload=np.frombuffer(payload, np.uint8))
    return bytes(TYPESTORE.serialize_cdr(message, PAYLOAD_TYPE))


def payload_from_cdr(data: bytes | memoryview) -> tuple[str, bytes]:
    """The key and exact payload that :func:`payload_cdr` wrote."""
    message = TYPESTORE.deserialize_cdr(bytes(data), PAYLOAD_TYPE)
    return message.key, np.asarray(message.payload, np.uint8).tobytes()


def message_stamp(message: Message) -> Time:
    """The sim time a message is of: its header's stamp, a clock's time."""
    if isinstance(message, Clock):
        return message.clock
    return message.header.stamp  # type: ignore[attr-defined]


def msgdef(ros_type: str) -> str:
    """``ros_type``'s definition with its dependencies (an MCAP ``ros2msg`` schema)."""
    return TYPESTORE.generate_msgdef(ros_type, ros_version=2)[0]
