"""Every message type of the system, with its msgpack encoder, decoder and validation
(docs/design.md#messages).

Payloads are msgpack maps whose field names are the ROS message fields (``header.stamp.sec``,
``ranges``, ``linear.x`` ...). Large numeric arrays (``LaserScan.ranges``, ``Image.data``,
``PointCloud.points``) travel as msgpack binary, little-endian float32 or uint8.

Deviations from ROS, each so that a derived message carries the stamp of the sensor sample it
was computed from: ``Twist``, ``Float32MultiArray`` and ``Int32`` carry a ``header``.

Decoding validates types, array lengths and, where a number must be finite, finiteness; and
what the algorithms downstream cannot take, where it is a property of the message: a scan's
angles must give a bounded beam count matching its ranges, an image must have pixels, a tag's
features must be a tag's image, a spiral centre must be a point or "no obstacle". Any failure
raises :class:`MessageError` naming the message and the field, and nothing else escapes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import msgpack
import numpy as np

from common.camera import tag_features_problem

NS_PER_S = 1_000_000_000
FULL_TURN_RAD = 2 * math.pi
ANGLE_TOLERANCE_RAD = 1e-6  # float rounding on a scan's angles (a full turn from -π to π)
MAX_SCAN_BEAMS = 1_000_000  # the most beams a scan's angles may imply (a LiDAR has thousands)


class MessageError(ValueError):
    """A payload that does not decode or validate; names the message type and the field."""

    def __init__(self, message: str, field_path: str, reason: str) -> None:
        self.message = message
        self.field = field_path
        self.reason = reason
        super().__init__(
            f"{message}.{field_path}: {reason}" if field_path else f"{message}: {reason}"
        )


class _Reader:
    """Typed access to one decoded msgpack map, raising MessageError with the field's path."""

    def __init__(self, message: str, data: Any, path: str = "") -> None:
        self.message = message
        self.path = path
        if not isinstance(data, dict):
            raise MessageError(message, path, f"expected a map, got {type(data).__name__}")
        self.data = data

    def _where(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, reason: str) -> MessageError:
        return MessageError(self.message, self._where(name), reason)

    def _get(self, name: str) -> Any:
        if name not in self.data:
            raise self.fail(name, "missing field")
        return self.data[name]

    def sub(self, name: str) -> _Reader:
        return _Reader(self.message, self._get(name), self._where(name))

    def float(self, name: str, finite: bool = True) -> float:
        value = self._get(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"expected a number, got {type(value).__name__}")
        value = float(value)
        if finite and not math.isfinite(value):
            raise self.fail(name, f"expected a finite number, got {value}")
        return value

    def int(self, name: str, minimum: int | None = None) -> int:
        value = self._get(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(name, f"expected an integer, got {type(value).__name__}")
        if minimum is not None and value < minimum:
            raise self.fail(name, f"expected an integer >= {minimum}, got {value}")
        return value

    def bool(self, name: str) -> bool:
        value = self._get(name)
        if not isinstance(value, bool):
            raise self.fail(name, f"expected a boolean, got {type(value).__name__}")
        return value

    def str(self, name: str) -> str:
        value = self._get(name)
        if not isinstance(value, str):
            raise self.fail(name, f"expected a string, got {type(value).__name__}")
        return value

    def strs(self, name: str) -> list[str]:
        value = self._get(name)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(name, "expected a list of strings")
        return list(value)

    def float_list(self, name: str, length: int | None = None, finite: bool = True) -> list[float]:
        """A list of numbers as Python floats (small arrays travel as msgpack lists), checked
        without numpy: on lists of a few values its per-call cost is most of a decode."""
        value = self._get(name)
        if not isinstance(value, list):
            raise self.fail(name, "expected a list of numbers")
        numbers = []
        for v in value:
            kind = type(v)  # bool is not a number here: type(True) is bool, not int
            if kind is float:
                numbers.append(v)
            elif kind is int:
                numbers.append(float(v))
            else:
                raise self.fail(name, "expected a list of numbers")
        if length is not None and len(numbers) != length:
            raise self.fail(name, f"expected {length} values, got {len(numbers)}")
        if finite and not all(map(math.isfinite, numbers)):
            raise self.fail(name, "expected finite numbers, got NaN or inf")
        return numbers

    def floats(self, name: str, length: int | None = None, finite: bool = True) -> np.ndarray:
        """A list of numbers as a float64 array."""
        return np.asarray(self.float_list(name, length, finite), dtype=np.float64)

    def f32_binary(self, name: str, length: int | None = None, finite: bool = False) -> np.ndarray:
        """A little-endian float32 array sent as msgpack binary."""
        value = self._get(name)
        if not isinstance(value, bytes):
            raise self.fail(name, f"expected float32 binary, got {type(value).__name__}")
        if len(value) % 4:
            raise self.fail(name, f"binary length {len(value)} is not a multiple of 4")
        array = np.frombuffer(value, dtype="<f4")
        self._check_array(name, array, length, finite)
        return array

    def binary(self, name: str, length: int | None = None) -> bytes:
        value = self._get(name)
        if not isinstance(value, bytes):
            raise self.fail(name, f"expected binary, got {type(value).__name__}")
        if length is not None and len(value) != length:
            raise self.fail(name, f"expected {length} bytes, got {len(value)}")
        return value

    def maps(self, name: str) -> list[_Reader]:
        value = self._get(name)
        if not isinstance(value, list):
            raise self.fail(name, f"expected a list, got {type(value).__name__}")
        return [
            _Reader(self.message, item, f"{self._where(name)}[{i}]") for i, item in enumerate(value)
        ]

    def _check_array(self, name: str, array: np.ndarray, length: int | None, finite: bool) -> None:
        if length is not None and array.size != length:
            raise self.fail(name, f"expected {length} values, got {array.size}")
        if finite and not np.all(np.isfinite(array)):
            raise self.fail(name, "expected finite numbers, got NaN or inf")


class Message:
    """Base of every message: ``encode()`` to msgpack bytes, ``decode(payload)`` back."""

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def read(cls, r: _Reader, **constraints: Any) -> Self:
        raise NotImplementedError

    def encode(self) -> bytes:
        return msgpack.packb(self.to_dict(), use_bin_type=True)

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview, **constraints: Any) -> Self:
        try:
            data = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
        except Exception as exc:  # msgpack raises several unrelated types on bad input
            raise MessageError(cls.__name__, "", f"not a msgpack payload ({exc})") from exc
        return cls.read(_Reader(cls.__name__, data), **constraints)


# --- std_msgs / builtin_interfaces -----------------------------------------------------------


@dataclass(slots=True)
class Time(Message):
    """builtin_interfaces/Time."""

    sec: int = 0
    nanosec: int = 0

    @classmethod
    def from_ns(cls, ns: int) -> Time:
        return cls(int(ns // NS_PER_S), int(ns % NS_PER_S))

    @classmethod
    def from_s(cls, seconds: float) -> Time:
        return cls.from_ns(round(seconds * NS_PER_S))

    @property
    def ns(self) -> int:
        return self.sec * NS_PER_S + self.nanosec

    @property
    def s(self) -> float:
        return self.sec + self.nanosec / NS_PER_S

    def to_dict(self) -> dict[str, Any]:
        return {"sec": self.sec, "nanosec": self.nanosec}

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Time:
        nanosec = r.int("nanosec", minimum=0)
        if nanosec >= NS_PER_S:
            raise r.fail("nanosec", f"expected < {NS_PER_S}, got {nanosec}")
        return cls(r.int("sec"), nanosec)


@dataclass(slots=True)
class Header(Message):
    """std_msgs/Header: the stamp of the sensor sample a message comes from, and its frame."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""

    @classmethod
    def at(cls, stamp_ns: int, frame_id: str = "") -> Header:
        return cls(Time.from_ns(stamp_ns), frame_id)

    def to_dict(self) -> dict[str, Any]:
        return {"stamp": self.stamp.to_dict(), "frame_id": self.frame_id}

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Header:
        return cls(Time.read(r.sub("stamp")), r.str("frame_id"))


def _header(r: _Reader) -> Header:
    return Header.read(r.sub("header"))


@dataclass(slots=True)
class Vector3(Message):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"x": float(self.x), "y": float(self.y), "z": float(self.z)}

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Vector3:
        return cls(r.float("x"), r.float("y"), r.float("z"))


def tag_features_or_lost(data: np.ndarray) -> str | None:
    """``NS/ibvs/vf``: a tag's 8 features (:func:`common.camera.tag_features_problem`), or all
    NaN when the tag is not seen; why not, else None."""
    if data.size and np.all(np.isnan(data)):
        return None
    return tag_features_problem(data)


def polar_point_or_none(data: np.ndarray) -> str | None:
    """``NS/spiral/center``: (d, θ) of O_s, d ≥ 0 and θ within ±π, or d NaN for "no
    obstacle" (as laser_processing sends it, θ NaN too; its subscribers test d alone, so θ is
    then not read); why not, else None."""
    if data.size != 2:
        return "expected (d, θ)"
    d, theta = float(data[0]), float(data[1])
    if math.isnan(d):
        return None
    if not (math.isfinite(d) and d >= 0):
        return f"expected d >= 0, or NaN for no obstacle, got {d}"
    if not (math.isfinite(theta) and abs(theta) <= math.pi):
        return f"expected θ within ±π where d is a distance, got {theta}"
    return None


@dataclass(slots=True)
class Float32MultiArray(Message):
    """std_msgs/Float32MultiArray (no layout; with a header). NaN is allowed unless the topic
    requires finite data (``finite=True``), since a NaN spiral centre means "no obstacle".
    A topic's ``content`` names what its values must be (:data:`CONTENTS`)."""

    CONTENTS: ClassVar[dict[str, Callable[[np.ndarray], str | None]]] = {
        "tag_features": tag_features_or_lost,
        "polar_point": polar_point_or_none,
    }

    header: Header = field(default_factory=Header)
    data: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"header": self.header.to_dict(), "data": [float(v) for v in self.data]}

    @classmethod
    def read(
        cls,
        r: _Reader,
        length: int | None = None,
        finite: bool = False,
        content: str | None = None,
        **_: Any,
    ) -> Self:
        data = r.floats("data", length, finite)
        problem = cls.CONTENTS[content](data) if content is not None else None
        if problem is not None:
            raise r.fail("data", problem)
        return cls(_header(r), data.tolist())


@dataclass(slots=True)
class Int32(Message):
    """std_msgs/Int32, with a header."""

    header: Header = field(default_factory=Header)
    data: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"header": self.header.to_dict(), "data": int(self.data)}

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Int32:
        return cls(_header(r), r.int("data"))


# --- sensor_msgs -----------------------------------------------------------------------------


@dataclass(slots=True)
class LaserScan(Message):
    """sensor_msgs/LaserScan; ``ranges`` as float32 binary, ``inf`` where a beam has no return."""

    header: Header = field(default_factory=Header)
    angle_min: float = 0.0
    angle_max: float = 0.0
    angle_increment: float = 0.0
    time_increment: float = 0.0
    scan_time: float = 0.0
    range_min: float = 0.0
    range_max: float = 0.0
    ranges: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    @property
    def beam_count(self) -> int:
        return round((self.angle_max - self.angle_min) / self.angle_increment) + 1

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "angle_min": float(self.angle_min),
            "angle_max": float(self.angle_max),
            "angle_increment": float(self.angle_increment),
            "time_increment": float(self.time_increment),
            "scan_time": float(self.scan_time),
            "range_min": float(self.range_min),
            "range_max": float(self.range_max),
            "ranges": np.ascontiguousarray(self.ranges, dtype="<f4").tobytes(),
            "intensities": np.ascontiguousarray(self.intensities, dtype="<f4").tobytes(),
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> LaserScan:
        scan = cls(
            header=_header(r),
            angle_min=r.float("angle_min"),
            angle_max=r.float("angle_max"),
            angle_increment=r.float("angle_increment"),
            time_increment=r.float("time_increment"),
            scan_time=r.float("scan_time"),
            range_min=r.float("range_min"),
            range_max=r.float("range_max"),
        )
        turn = FULL_TURN_RAD + ANGLE_TOLERANCE_RAD
        for name in ("angle_min", "angle_max"):
            if abs(getattr(scan, name)) > turn:
                raise r.fail(name, f"expected within ±2π, got {getattr(scan, name)}")
        if not scan.angle_min <= scan.angle_max <= scan.angle_min + turn:
            raise r.fail("angle_max", "expected angle_min <= angle_max <= angle_min + 2π")
        if scan.angle_increment <= 0:
            raise r.fail("angle_increment", f"expected > 0, got {scan.angle_increment}")
        if not (scan.angle_max - scan.angle_min) / scan.angle_increment < MAX_SCAN_BEAMS:
            raise r.fail(
                "angle_increment",
                f"{scan.angle_increment} implies more than {MAX_SCAN_BEAMS} beams",
            )
        if scan.range_min < 0:
            raise r.fail("range_min", f"expected >= 0, got {scan.range_min}")
        if scan.range_max <= scan.range_min:
            raise r.fail("range_max", f"expected > range_min = {scan.range_min}")
        scan.ranges = r.f32_binary("ranges", scan.beam_count)
        scan.intensities = r.f32_binary("intensities")
        if scan.intensities.size not in (0, scan.ranges.size):
            raise r.fail("intensities", f"expected 0 or {scan.ranges.size} values")
        return scan


@dataclass(slots=True)
class Image(Message):
    """sensor_msgs/Image; ``data`` as binary, row-major, ``step`` bytes a row: uint8 colour or
    mono, or ``32FC1`` depth (float32 little-endian metres, REP 118)."""

    DEPTH_ENCODING: ClassVar[str] = "32FC1"
    CHANNELS: ClassVar[dict[str, int]] = {"rgb8": 3, "bgr8": 3, "mono8": 1, DEPTH_ENCODING: 1}
    DTYPES: ClassVar[dict[str, str]] = {DEPTH_ENCODING: "<f4"}  # the rest are uint8
    EIGHT_BIT: ClassVar[tuple[str, ...]] = ("rgb8", "bgr8", "mono8")  # what a detector takes

    header: Header = field(default_factory=Header)
    height: int = 0
    width: int = 0
    encoding: str = "rgb8"
    is_bigendian: int = 0
    step: int = 0
    data: bytes = b""

    @classmethod
    def bytes_per_pixel(cls, encoding: str) -> int:
        return cls.CHANNELS[encoding] * np.dtype(cls.DTYPES.get(encoding, np.uint8)).itemsize

    @classmethod
    def from_array(cls, header: Header, pixels: np.ndarray, encoding: str = "rgb8") -> Image:
        pixels = np.ascontiguousarray(pixels, dtype=cls.DTYPES.get(encoding, np.uint8))
        height, width = pixels.shape[:2]
        return cls(header, height, width, encoding, 0, pixels.strides[0], pixels.tobytes())

    def to_array(self) -> np.ndarray:
        channels = self.CHANNELS[self.encoding]
        shape = (self.height, self.width, channels) if channels > 1 else (self.height, self.width)
        dtype = self.DTYPES.get(self.encoding, np.uint8)
        return np.frombuffer(self.data, dtype).reshape(shape)

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "height": self.height,
            "width": self.width,
            "encoding": self.encoding,
            "is_bigendian": self.is_bigendian,
            "step": self.step,
            "data": bytes(self.data),
        }

    @classmethod
    def read(cls, r: _Reader, encodings: tuple[str, ...] | None = None, **_: Any) -> Image:
        """``encodings``: those the topic carries (all that :data:`CHANNELS` knows if None)."""
        encoding = r.str("encoding")
        known = cls.CHANNELS if encodings is None else encodings
        if encoding not in known or encoding not in cls.CHANNELS:
            raise r.fail("encoding", f"expected one of {sorted(known)}, got {encoding!r}")
        height, width = r.int("height", minimum=1), r.int("width", minimum=1)
        step = r.int("step", minimum=0)
        if step != width * cls.bytes_per_pixel(encoding):
            raise r.fail(
                "step",
                f"expected width * bytes per pixel = {width * cls.bytes_per_pixel(encoding)}",
            )
        is_bigendian = r.int("is_bigendian")
        if is_bigendian and encoding in cls.DTYPES:
            raise r.fail("is_bigendian", f"expected 0 (little-endian) for {encoding}")
        return cls(
            _header(r), height, width, encoding, is_bigendian, step, r.binary("data", height * step)
        )


@dataclass(slots=True)
class JointState(Message):
    """sensor_msgs/JointState; look joints up by name with :meth:`position_of`, never by index."""

    header: Header = field(default_factory=Header)
    name: list[str] = field(default_factory=list)
    position: list[float] = field(default_factory=list)
    velocity: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)

    def position_of(self, joint: str) -> float:
        return self.position[self.name.index(joint)]

    def velocity_of(self, joint: str) -> float:
        return self.velocity[self.name.index(joint)]

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "name": list(self.name),
            "position": [float(v) for v in self.position],
            "velocity": [float(v) for v in self.velocity],
            "effort": [float(v) for v in self.effort],
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> JointState:
        names = r.strs("name")
        n = len(names)
        msg = cls(_header(r), names, r.float_list("position", n))
        for attr in ("velocity", "effort"):
            values = r.float_list(attr)
            if len(values) not in (0, n):
                raise r.fail(attr, f"expected 0 or {n} values, got {len(values)}")
            setattr(msg, attr, values)
        return msg


@dataclass(slots=True)
class PointCloud(Message):
    """sensor_msgs/PointCloud without channels; ``points`` as float32 binary x, y, z triples."""

    header: Header = field(default_factory=Header)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))

    def to_dict(self) -> dict[str, Any]:
        points = np.ascontiguousarray(self.points, dtype="<f4").reshape(-1, 3)
        return {"header": self.header.to_dict(), "points": points.tobytes()}

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> PointCloud:
        flat = r.f32_binary("points", finite=True)
        if flat.size % 3:
            raise r.fail("points", f"expected x, y, z triples, got {flat.size} values")
        return cls(_header(r), flat.reshape(-1, 3))


# --- geometry_msgs / trajectory_msgs / visualization_msgs -------------------------------------


@dataclass(slots=True)
class Twist(Message):
    """geometry_msgs/Twist, with a header (the control tick it was computed at). All finite."""

    header: Header = field(default_factory=Header)
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)

    @classmethod
    def planar(cls, header: Header, v: float, omega: float) -> Twist:
        return cls(header, Vector3(x=v), Vector3(z=omega))

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "linear": self.linear.to_dict(),
            "angular": self.angular.to_dict(),
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Twist:
        return cls(_header(r), Vector3.read(r.sub("linear")), Vector3.read(r.sub("angular")))


@dataclass(slots=True)
class JointTrajectoryPoint(Message):
    positions: list[float] = field(default_factory=list)
    velocities: list[float] = field(default_factory=list)
    time_from_start: Time = field(default_factory=Time)

    def to_dict(self) -> dict[str, Any]:
        return {
            "positions": [float(v) for v in self.positions],
            "velocities": [float(v) for v in self.velocities],
            "time_from_start": self.time_from_start.to_dict(),
        }


@dataclass(slots=True)
class JointTrajectory(Message):
    """trajectory_msgs/JointTrajectory; each point's positions match ``joint_names``, finite."""

    header: Header = field(default_factory=Header)
    joint_names: list[str] = field(default_factory=list)
    points: list[JointTrajectoryPoint] = field(default_factory=list)

    def target_of(self, joint: str) -> float:
        """The first point's position of ``joint``."""
        return self.points[0].positions[self.joint_names.index(joint)]

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "joint_names": list(self.joint_names),
            "points": [p.to_dict() for p in self.points],
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> JointTrajectory:
        names = r.strs("joint_names")
        points = []
        for p in r.maps("points"):
            velocities = p.floats("velocities")
            if velocities.size not in (0, len(names)):
                raise p.fail("velocities", f"expected 0 or {len(names)} values")
            points.append(
                JointTrajectoryPoint(
                    p.float_list("positions", len(names)),
                    velocities.tolist(),
                    Time.read(p.sub("time_from_start")),
                )
            )
        if not points:
            raise r.fail("points", "expected at least one point")
        return cls(_header(r), names, points)


@dataclass(slots=True)
class Marker(Message):
    """visualization_msgs/Marker, the fields we use: a coloured shape at a pose."""

    SPHERE: ClassVar[int] = 2
    ADD: ClassVar[int] = 0

    header: Header = field(default_factory=Header)
    ns: str = ""
    id: int = 0
    type: int = 2
    action: int = 0
    position: Vector3 = field(default_factory=Vector3)
    scale: Vector3 = field(default_factory=lambda: Vector3(0.1, 0.1, 0.1))
    color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    def to_dict(self) -> dict[str, Any]:
        r, g, b, a = (float(c) for c in self.color)
        return {
            "header": self.header.to_dict(),
            "ns": self.ns,
            "id": self.id,
            "type": self.type,
            "action": self.action,
            "pose": {
                "position": self.position.to_dict(),
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
            "scale": self.scale.to_dict(),
            "color": {"r": r, "g": g, "b": b, "a": a},
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Marker:
        color = r.sub("color")
        pose = r.sub("pose")
        # A marker for an absent point (no obstacle) carries NaN coordinates.
        position = pose.sub("position")
        return cls(
            _header(r),
            r.str("ns"),
            r.int("id"),
            r.int("type"),
            r.int("action"),
            Vector3(*(position.float(a, finite=False) for a in "xyz")),
            Vector3.read(r.sub("scale")),
            tuple(color.float(c) for c in "rgba"),
        )


# --- ours -------------------------------------------------------------------------------------


@dataclass(slots=True)
class TagDetection(Message):
    """The detector's verdict on one image: the tag is visible (with its 4 corners in pixels,
    u0, v0, ... u3, v3, in the detector's order) or lost (empty corners, id -1)."""

    header: Header = field(default_factory=Header)
    visible: bool = False
    id: int = -1
    corners: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "visible": self.visible,
            "id": self.id,
            "corners": [float(c) for c in self.corners],
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> TagDetection:
        visible = r.bool("visible")
        corners = r.floats("corners", 8 if visible else 0)
        return cls(_header(r), visible, r.int("id"), corners.tolist())


@dataclass(slots=True)
class MixStatus(Message):
    """The mixer's state each tick (docs/design.md#mixer-states): which state and controller drive
    the robot,
    whether it arrived or lost the target, and the sensor stamps its command came from."""

    header: Header = field(default_factory=Header)
    state: int = 0
    criterion: str = ""
    controller: str = "ibvs"
    arrived: bool = False
    target_lost: bool = False
    d_os: float = math.nan
    corner_error_px: float = math.nan
    guard: bool = False
    scan_stamp_ns: int = -1
    image_stamp_ns: int = -1

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "state": self.state,
            "criterion": self.criterion,
            "controller": self.controller,
            "arrived": self.arrived,
            "target_lost": self.target_lost,
            "d_os": float(self.d_os),
            "corner_error_px": float(self.corner_error_px),
            "guard": self.guard,
            "scan_stamp_ns": self.scan_stamp_ns,
            "image_stamp_ns": self.image_stamp_ns,
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> MixStatus:
        return cls(
            _header(r),
            r.int("state"),
            r.str("criterion"),
            r.str("controller"),
            r.bool("arrived"),
            r.bool("target_lost"),
            r.float("d_os", finite=False),
            r.float("corner_error_px", finite=False),
            r.bool("guard"),
            r.int("scan_stamp_ns"),
            r.int("image_stamp_ns"),
        )


@dataclass(slots=True)
class SimTruth(Message):
    """Ground truth from the sim, for reports and tests only: no controller may read it.

    ``pose`` is the base's x, y (m), yaw (rad) in the world; ``camera`` the optical centre's
    x, y, z (m) and heading (rad); ``contacts`` names the non-floor geoms touching the robot.
    """

    header: Header = field(default_factory=Header)
    pose: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    head_pan: float = 0.0
    camera: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0])
    contacts: list[str] = field(default_factory=list)
    clearance_m: float = math.inf
    deadline_misses: int = 0

    @property
    def collision(self) -> bool:
        return bool(self.contacts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "header": self.header.to_dict(),
            "pose": [float(v) for v in self.pose],
            "head_pan": float(self.head_pan),
            "camera": [float(v) for v in self.camera],
            "velocity": [float(v) for v in self.velocity],
            "contacts": list(self.contacts),
            "clearance_m": float(self.clearance_m),
            "deadline_misses": self.deadline_misses,
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> SimTruth:
        return cls(
            _header(r),
            r.float_list("pose", 3),
            r.float("head_pan"),
            r.float_list("camera", 4),
            r.float_list("velocity", 2),
            r.strs("contacts"),
            r.float("clearance_m", finite=False),
            r.int("deadline_misses", minimum=0),
        )


@dataclass(slots=True)
class Clock(Message):
    """rosgraph_msgs/Clock, plus what lockstep needs (docs/design.md#lockstep): the tick's index
    and period, which sensors were sampled at this tick, and each sensor chain's declared
    latency, so each service knows what to wait for and what it may see."""

    clock: Time = field(default_factory=Time)
    tick: int = 0
    period_ns: int = 0
    scan: bool = False
    image: bool = False
    depth: bool = False  # the head camera's depth was rendered (at scan ticks, when it is)
    image_latency: int = 0  # lockstep: ticks from an image to the commands computed from it
    scan_latency: int = 0  # lockstep: ticks from a scan to the commands computed from it

    @property
    def ns(self) -> int:
        return self.clock.ns

    def to_dict(self) -> dict[str, Any]:
        return {
            "clock": self.clock.to_dict(),
            "tick": self.tick,
            "period_ns": self.period_ns,
            "scan": self.scan,
            "image": self.image,
            "depth": self.depth,
            "image_latency": self.image_latency,
            "scan_latency": self.scan_latency,
        }

    @classmethod
    def read(cls, r: _Reader, **_: Any) -> Clock:
        return cls(
            Time.read(r.sub("clock")),
            r.int("tick", minimum=0),
            r.int("period_ns", minimum=1),
            r.bool("scan"),
            r.bool("image"),
            r.bool("depth"),
            r.int("image_latency", minimum=0),
            r.int("scan_latency", minimum=0),
        )
