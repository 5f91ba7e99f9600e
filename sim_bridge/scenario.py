"""Scenario files (SPEC §6): TOML into frozen dataclasses, every field validated.

Units: metres, and degrees for the angles a person types (``*_deg``); world frame x forward, y
left, z up. A bad file raises :class:`ScenarioError` naming the file, the field
(``obstacles[2].size``) and what was expected. ``NAME|FILE`` resolves a catalogue name (a file
of ``scenarios/``) or a path.

Defaults, as SPEC §6 states them: ``yaw_deg`` 0, a sphere resting on the floor (``z`` = its
radius), no obstacles; and ``description`` empty, ``robot.head_deg`` 0.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

CATALOGUE_DIR = Path(__file__).with_name("scenarios")
PROP_TYPES = ("box", "table", "chair", "l_sofa", "armchair")
OBSTACLE_TYPES = (*PROP_TYPES, "cylinder", "sphere", "wall")
TAG_IDS = 587  # ids of the tag36h11 dictionary (cv2.aruco's DICT_APRILTAG_36h11)
_MISSING = object()


class ScenarioError(ValueError):
    """A bad scenario: names the file, the field and what was expected."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source = source
        self.field = field
        self.reason = reason
        super().__init__(f"{source}: {field}: {reason}" if field else f"{source}: {reason}")


@dataclass(frozen=True)
class RobotStart:
    """The robot's start: ``pose`` = x (m), y (m), yaw (deg); the head's pan (deg)."""

    pose: tuple[float, float, float]
    head_deg: float

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.pose[2])

    @property
    def head_rad(self) -> float:
        return math.radians(self.head_deg)


@dataclass(frozen=True)
class Target:
    """The tag: centre (m, world), the direction its printed face looks to (deg), outer side
    of the black border (m), id, and the camera-to-tag distance at the goal (m)."""

    position: tuple[float, float, float]
    yaw_deg: float
    size: float
    id: int
    standoff: float

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg)


@dataclass(frozen=True)
class Prop:
    """A box or a piece of furniture (``type``) filling the box ``size`` = full extents x, y,
    z (m) before its yaw, standing on the floor at ``position`` = x, y (m)."""

    type: str
    position: tuple[float, float]
    yaw_deg: float
    size: tuple[float, float, float]

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the floor at ``position`` = x, y (m)."""

    type: ClassVar[str] = "cylinder"
    position: tuple[float, float]
    radius: float
    height: float


@dataclass(frozen=True)
class Sphere:
    """A sphere centred at ``position`` = x, y (m) and height ``z`` (m)."""

    type: ClassVar[str] = "sphere"
    position: tuple[float, float]
    radius: float
    z: float


@dataclass(frozen=True)
class Wall:
    """A wall on the floor from ``start`` to ``end`` (x, y in m; the file's ``from``, ``to``)."""

    type: ClassVar[str] = "wall"
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float


Obstacle = Prop | Cylinder | Sphere | Wall


@dataclass(frozen=True)
class Scenario:
    """One scene (SPEC §6); ``source`` is the file it was read from."""

    name: str
    description: str
    timeout_s: float
    robot: RobotStart
    target: Target
    obstacles: tuple[Obstacle, ...]
    source: str


class _Table:
    """Typed access to one TOML table; raises ScenarioError with the field's path. Call
    :meth:`finish` after reading every field, to reject unknown keys."""

    def __init__(self, source: str, path: str, data: Any) -> None:
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ScenarioError(source, path, f"expected a table, got {_kind(data)}")
        self.data = data
        self.read: set[str] = set()

    def where(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, reason: str) -> ScenarioError:
        return ScenarioError(self.source, self.where(name), reason)

    def get(self, name: str, expected: str, default: Any = _MISSING) -> Any:
        self.read.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.fail(name, f"missing field (expected {expected})")
        return default

    def number(self, name: str, positive: bool = False, default: Any = _MISSING) -> float:
        expected = "a number > 0" if positive else "a number"
        value = self.get(name, expected, default)
        if not _is_number(value) or (positive and not value > 0):
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return float(value)

    def integer(self, name: str, low: int, high: int) -> int:
        expected = f"an integer from {low} to {high}"
        value = self.get(name, expected)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return value

    def string(self, name: str, default: Any = _MISSING) -> str:
        value = self.get(name, "a string", default)
        if not isinstance(value, str):
            raise self.fail(name, f"expected a string, got {value!r}")
        return value

    def vector(self, name: str, length: int, positive: bool = False) -> tuple[float, ...]:
        expected = f"{length} numbers" + (" > 0" if positive else "")
        value = self.get(name, f"[{', '.join(['...'] * length)}], {expected}")
        if (
            not isinstance(value, list)
            or len(value) != length
            or not all(_is_number(v) and (not positive or v > 0) for v in value)
        ):
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return tuple(float(v) for v in value)

    def table(self, name: str) -> _Table:
        return _Table(self.source, self.where(name), self.get(name, "a table"))

    def tables(self, name: str) -> list[_Table]:
        value = self.get(name, "an array of tables", [])
        if not isinstance(value, list):
            raise self.fail(name, f"expected an array of tables ([[{name}]]), got {_kind(value)}")
        return [_Table(self.source, f"{self.where(name)}[{i}]", v) for i, v in enumerate(value)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.read)
        if unknown:
            known = ", ".join(sorted(self.read))
            raise self.fail(unknown[0], f"unknown key (expected one of: {known})")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _kind(value: Any) -> str:
    return {dict: "a table", list: "an array", str: "a string"}.get(type(value), repr(value))


def _robot(t: _Table) -> RobotStart:
    start = RobotStart(t.vector("pose", 3), t.number("head_deg", default=0.0))
    t.finish()
    return start


def _target(t: _Table) -> Target:
    target = Target(
        position=t.vector("position", 3),
        yaw_deg=t.number("yaw_deg"),
        size=t.number("size", positive=True),
        id=t.integer("id", 0, TAG_IDS - 1),
        standoff=t.number("standoff", positive=True),
    )
    t.finish()
    return target


def _prop(t: _Table, kind: str) -> Prop:
    return Prop(
        kind, t.vector("position", 2), t.number("yaw_deg", default=0.0), t.vector("size", 3, True)
    )


def _cylinder(t: _Table, _: str) -> Cylinder:
    return Cylinder(t.vector("position", 2), t.number("radius", True), t.number("height", True))


def _sphere(t: _Table, _: str) -> Sphere:
    position, radius = t.vector("position", 2), t.number("radius", True)
    return Sphere(position, radius, t.number("z", default=radius))


def _wall(t: _Table, _: str) -> Wall:
    start, end = t.vector("from", 2), t.vector("to", 2)
    if start == end:
        raise t.fail("to", f"expected a point other than from = {list(start)}")
    return Wall(start, end, t.number("thickness", True), t.number("height", True))


_READERS: dict[str, Callable[[_Table, str], Obstacle]] = {
    **dict.fromkeys(PROP_TYPES, _prop),
    "cylinder": _cylinder,
    "sphere": _sphere,
    "wall": _wall,
}


def _obstacle(t: _Table) -> Obstacle:
    kind = t.get("type", f"one of {', '.join(OBSTACLE_TYPES)}")
    if kind not in _READERS:
        raise t.fail("type", f"expected one of {', '.join(OBSTACLE_TYPES)}, got {kind!r}")
    obstacle = _READERS[kind](t, kind)
    t.finish()
    return obstacle


def parse_scenario(data: dict[str, Any], source: str) -> Scenario:
    """A scenario from a TOML document already parsed; ``source`` names it in errors."""
    top = _Table(source, "", data)
    scenario = Scenario(
        name=top.string("name"),
        description=top.string("description", default=""),
        timeout_s=top.number("timeout_s", positive=True),
        robot=_robot(top.table("robot")),
        target=_target(top.table("target")),
        obstacles=tuple(_obstacle(t) for t in top.tables("obstacles")),
        source=source,
    )
    top.finish()
    return scenario


def catalogue() -> tuple[str, ...]:
    """The names of the shipped scenes."""
    return tuple(sorted(p.stem for p in CATALOGUE_DIR.glob("*.toml")))


def resolve(name_or_file: str | Path) -> Path:
    """The file of a catalogue name, or ``name_or_file`` itself when it names a file."""
    text = str(name_or_file)
    if text in catalogue():
        return CATALOGUE_DIR / f"{text}.toml"
    path = Path(text)
    if path.is_file():
        return path
    if path.suffix == ".toml" or len(path.parts) > 1:
        raise ScenarioError(text, "", "file not found")
    raise ScenarioError(
        text, "", f"neither a scenario file nor a catalogue name ({', '.join(catalogue())})"
    )


def load_scenario(name_or_file: str | Path) -> Scenario:
    """Read and validate ``NAME|FILE``."""
    path = resolve(name_or_file)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "", f"not valid TOML ({exc})") from None
    except OSError as exc:
        raise ScenarioError(str(path), "", f"cannot be read ({exc.strerror})") from None
    return parse_scenario(data, str(path))
