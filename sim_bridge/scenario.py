"""Scenario files: TOML into frozen dataclasses, every field validated (docs/scenarios.md).

Units: metres, and degrees for the angles a person types (``*_deg``); world frame x forward, y
left, z up. A bad file raises :class:`ScenarioError` naming the file, the field
(``obstacles[2].size``) and what was expected. ``NAME|FILE`` resolves a catalogue name (a file
of ``scenarios/``) or a path.

Defaults, as docs/scenarios.md states them: ``yaw_deg`` 0, a sphere resting on the floor (``z``
= its radius), no obstacles; and ``description`` empty, ``robot.head_deg`` 0.

A scene holds one robot (``[robot]`` and ``[target]``) or several sharing the world
(``[[robots]]``, each with a ``name``, its start and its own ``[robots.target]``;
docs/scenarios.md#several-robots): each robot's pipeline runs in the namespace ``NS/name``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from common.goal import Target, parse_target
from common.scenario_file import ScenarioError, Table
from common.topics import check_namespace

CATALOGUE_DIR = Path(__file__).with_name("scenarios")
ROBOTS_DIR = CATALOGUE_DIR / "robots"  # the scenes of several robots, apart from the catalogue
PROP_TYPES = ("box", "table", "chair", "l_sofa", "armchair")
OBSTACLE_TYPES = (*PROP_TYPES, "cylinder", "sphere", "wall")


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
class RobotEntry:
    """One robot of a scene: its ``name`` (its namespace's last segment; empty for the one robot
    of a ``[robot]`` scene), its start and its tag."""

    name: str
    start: RobotStart
    target: Target


@dataclass(frozen=True)
class Scenario:
    """One scene (docs/scenarios.md); ``source`` is the file it was read from. ``robot`` and
    ``target`` are the first robot's (the only one's in a ``[robot]`` scene)."""

    name: str
    description: str
    timeout_s: float
    robots: tuple[RobotEntry, ...]
    obstacles: tuple[Obstacle, ...]
    source: str

    @property
    def robot(self) -> RobotStart:
        return self.robots[0].start

    @property
    def target(self) -> Target:
        return self.robots[0].target

    @property
    def several(self) -> bool:
        """Whether the scene is a ``[[robots]]`` one (each robot in a namespace of its own)."""
        return bool(self.robots[0].name)


def _robot(t: Table) -> RobotStart:
    start = RobotStart(t.vector("pose", 3), t.number("head_deg", default=0.0))
    t.finish()
    return start


def _robot_entry(t: Table) -> RobotEntry:
    name = t.string("name")
    try:
        check_namespace(name)
    except ValueError:
        raise t.fail("name", f"expected letters, digits, '_' or '-', got {name!r}") from None
    if "/" in name:
        raise t.fail("name", f"expected one namespace segment (no '/'), got {name!r}")
    start = RobotStart(t.vector("pose", 3), t.number("head_deg", default=0.0))
    target = parse_target(t.table("target"))
    t.finish()
    return RobotEntry(name, start, target)


def _robots(top: Table) -> tuple[RobotEntry, ...]:
    """The scene's robots: ``[robot]`` and ``[target]``, or ``[[robots]]`` (not both)."""
    if "robots" not in top.data:
        return (RobotEntry("", _robot(top.table("robot")), parse_target(top.table("target"))),)
    for single in ("robot", "target"):
        if single in top.data:
            raise top.fail(single, "expected either [robot] and [target] or [[robots]], not both")
    tables = top.tables("robots")
    if not tables:
        raise top.fail("robots", "expected at least one [[robots]] entry")
    robots = tuple(_robot_entry(t) for t in tables)
    for i, entry in enumerate(robots):
        for earlier in robots[:i]:
            if entry.name == earlier.name:
                raise top.fail(f"robots[{i}].name", f"{entry.name!r} is already a robot's name")
            if entry.target.id == earlier.target.id:
                raise top.fail(
                    f"robots[{i}].target.id",
                    f"tag {entry.target.id} is already robot {earlier.name!r}'s: each robot "
                    "needs a tag of its own",
                )
    return robots


def _prop(t: Table, kind: str) -> Prop:
    return Prop(
        kind, t.vector("position", 2), t.number("yaw_deg", default=0.0), t.vector("size", 3, True)
    )


def _cylinder(t: Table, _: str) -> Cylinder:
    return Cylinder(t.vector("position", 2), t.number("radius", True), t.number("height", True))


def _sphere(t: Table, _: str) -> Sphere:
    position, radius = t.vector("position", 2), t.number("radius", True)
    return Sphere(position, radius, t.number("z", default=radius))


def _wall(t: Table, _: str) -> Wall:
    start, end = t.vector("from", 2), t.vector("to", 2)
    if start == end:
        raise t.fail("to", f"expected a point other than from = {list(start)}")
    return Wall(start, end, t.number("thickness", True), t.number("height", True))


_READERS: dict[str, Callable[[Table, str], Obstacle]] = {
    **dict.fromkeys(PROP_TYPES, _prop),
    "cylinder": _cylinder,
    "sphere": _sphere,
    "wall": _wall,
}


def _obstacle(t: Table) -> Obstacle:
    kind = t.get("type", f"one of {', '.join(OBSTACLE_TYPES)}")
    if kind not in _READERS:
        raise t.fail("type", f"expected one of {', '.join(OBSTACLE_TYPES)}, got {kind!r}")
    obstacle = _READERS[kind](t, kind)
    t.finish()
    return obstacle


def parse_scenario(data: dict[str, Any], source: str) -> Scenario:
    """A scenario from a TOML document already parsed; ``source`` names it in errors."""
    top = Table(source, "", data)
    scenario = Scenario(
        name=top.string("name"),
        description=top.string("description", default=""),
        timeout_s=top.number("timeout_s", positive=True),
        robots=_robots(top),
        obstacles=tuple(_obstacle(t) for t in top.tables("obstacles")),
        source=source,
    )
    top.finish()
    return scenario


def catalogue() -> tuple[str, ...]:
    """The names of the shipped scenes."""
    return tuple(sorted(p.stem for p in CATALOGUE_DIR.glob("*.toml")))


def robot_scenes() -> tuple[str, ...]:
    """The names of the shipped scenes of several robots (not in the catalogue's suite)."""
    return tuple(sorted(p.stem for p in ROBOTS_DIR.glob("*.toml")))


def resolve(name_or_file: str | Path) -> Path:
    """The file of a catalogue name or of a scene of several robots, or ``name_or_file``
    itself when it names a file."""
    text = str(name_or_file)
    if text in catalogue():
        return CATALOGUE_DIR / f"{text}.toml"
    if text in robot_scenes():
        return ROBOTS_DIR / f"{text}.toml"
    path = Path(text)
    if path.is_file():
        return path
    if path.suffix == ".toml" or len(path.parts) > 1:
        raise ScenarioError(text, "", "file not found")
    names = ", ".join((*catalogue(), *robot_scenes()))
    raise ScenarioError(text, "", f"neither a scenario file nor a catalogue name ({names})")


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
