"""The world builder: a scenario's scene MJCF, which includes the robot's
(docs/design.md#simulation).

The scene holds the floor, the obstacles (primitives, and furniture made of primitives that fit
the piece's ``size`` box before its yaw) and the tag: a thin plate whose printed face is at
``target.position``, looking along ``target.yaw_deg``, textured at build time from OpenCV's
``DICT_APRILTAG_36h11`` with a white margin around the black border.

Geom groups: obstacles :data:`OBSTACLE_GROUP` (the laser sees them), floor :data:`FLOOR_GROUP`
and tag :data:`TAG_GROUP` (the laser does not: the tag floats at camera height with no stand),
robot ``robot.ROBOT_GROUP``.

Several robots (a ``[[robots]]`` scene): each robot's MJCF is attached to the scene
(``mujoco.MjSpec.attach``) with its names prefixed ``NAME/`` (:func:`robot_prefix`), each tag is
its own plate (``tag_NAME``), and each robot's footprint cylinder is in
:data:`ROBOT_SHELL_GROUP`, which the lasers (but for the robot's own) and the cameras see: to
each robot the others are obstacles that move. The footprints collide with each other as with
the obstacles. Lights cast no shadows and the offscreen buffer has no
multisampling: a frame renders in a few milliseconds (docs/performance.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from common.goal import Target
from common.robot import Robot
from services.detector.detection import tag_dictionary
from sim_bridge import robot as robot_mjcf
from sim_bridge.params import SimParams
from sim_bridge.scenario import Cylinder, Obstacle, Prop, Scenario, Sphere, Wall

OBSTACLE_GROUP = 0
FLOOR_GROUP = 1
TAG_GROUP = 2
FLOOR_GEOM = "floor"
TAG_GEOM = "tag"
OBSTACLE_PREFIX = "obstacle"
ROBOT_FILE = "robot.xml"
TAG_FILE = "tag.png"
ROBOT_SHELL_GROUP = 4
"""Several robots: the group of each robot's footprint, which the other robots' sensors see."""


def robot_prefix(name: str) -> str:
    """The prefix of a robot's names in the model: ``NAME/``; none for a scene's one robot."""
    return f"{name}/" if name else ""


def tag_name(name: str) -> str:
    """The geom, material and texture name of a robot's tag (``tag`` for a scene's one robot)."""
    return f"{TAG_GEOM}_{name}" if name else TAG_GEOM


# Furniture proportions, as fractions of the piece's size (sx, sy, sz), taken from common
# furniture: a 1.2 x 0.8 x 0.75 m table has a 3.75 cm top on legs of 2.4 cm radius; a 0.9 m
# chair a seat at 0.45 m; a sofa is 0.45 of its smaller side deep; an armchair's seat is at
# 0.45 of its height, its arms at 0.65, its back 0.2 of its depth thick.
TABLE_TOP_THICKNESS = 0.05  # of sz
TABLE_LEG_RADIUS = 0.03  # of min(sx, sy); each leg's centre is 2 radii in from the edges
CHAIR_SEAT_HEIGHT = 0.5  # of sz
CHAIR_SEAT_THICKNESS = 0.05  # of sz
CHAIR_LEG_RADIUS = 0.04  # of min(sx, sy)
CHAIR_BACK_THICKNESS = 0.1  # of sx
SOFA_DEPTH = 0.45  # of min(sx, sy)
ARMCHAIR_SEAT_HEIGHT = 0.45  # of sz
ARMCHAIR_ARM_HEIGHT = 0.65  # of sz
ARMCHAIR_ARM_WIDTH = 0.15  # of sy
ARMCHAIR_BACK_THICKNESS = 0.2  # of sx

# Rendering: a headlight at the camera and a light from above; no shadows.
FLOOR_GRID_M = 0.5  # the floor plane's rendering grid (MJCF plane size[2])
HEADLIGHT = 'ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45" specular="0 0 0"'
TOP_LIGHT = 'pos="0 0 6" dir="0 0 -1" directional="true" diffuse="0.3 0.3 0.3" specular="0 0 0"'
MATERIALS = {
    "obstacle": "0.45 0.55 0.7 1",
    "wood": "0.55 0.38 0.22 1",
    "fabric": "0.35 0.45 0.35 1",
    "wall": "0.85 0.83 0.78 1",
}
_MATERIAL_OF = {
    "box": "obstacle",
    "cylinder": "obstacle",
    "sphere": "obstacle",
    "table": "wood",
    "chair": "wood",
    "l_sofa": "fabric",
    "armchair": "fabric",
    "wall": "wall",
}


@dataclass(frozen=True)
class Part:
    """One primitive of an obstacle: ``shape`` box | cylinder | sphere, MuJoCo's ``size``
    (box half extents, cylinder radius and half height, sphere radius; m) and its centre
    (m) in the obstacle's frame (x, y on the floor at the obstacle's position, z up)."""

    name: str
    shape: str
    size: tuple[float, ...]
    centre: tuple[float, float, float]


def _box(name: str, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> Part:
    """The box spanning [x0, x1] x [y0, y1] x [z0, z1] (m)."""
    return Part(
        name,
        "box",
        ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2),
        ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
    )


def _legs(sx: float, sy: float, height: float, radius: float) -> list[Part]:
    """Four vertical cylinders of ``radius`` from the floor to ``height``, two radii in from
    the corners of the sx x sy footprint."""
    ix, iy = sx / 2 - 2 * radius, sy / 2 - 2 * radius
    corners = ((ix, iy), (ix, -iy), (-ix, -iy), (-ix, iy))
    return [
        Part(f"leg{i}", "cylinder", (radius, height / 2), (x, y, height / 2))
        for i, (x, y) in enumerate(corners)
    ]


def box_parts(sx: float, sy: float, sz: float) -> list[Part]:
    return [_box("box", -sx / 2, sx / 2, -sy / 2, sy / 2, 0.0, sz)]


def table_parts(sx: float, sy: float, sz: float) -> list[Part]:
    """A top at height ``sz`` on four legs: a laser below the top sees only the legs."""
    top = TABLE_TOP_THICKNESS * sz
    legs = _legs(sx, sy, sz - top, TABLE_LEG_RADIUS * min(sx, sy))
    return [_box("top", -sx / 2, sx / 2, -sy / 2, sy / 2, sz - top, sz), *legs]


def chair_parts(sx: float, sy: float, sz: float) -> list[Part]:
    """A seat on four legs and a back along the -x edge (one sits facing +x)."""
    seat_top = CHAIR_SEAT_HEIGHT * sz
    seat_bottom = seat_top - CHAIR_SEAT_THICKNESS * sz
    back = CHAIR_BACK_THICKNESS * sx
    return [
        _box("seat", -sx / 2, sx / 2, -sy / 2, sy / 2, seat_bottom, seat_top),
        _box("back", -sx / 2, -sx / 2 + back, -sy / 2, sy / 2, seat_top, sz),
        *_legs(sx, sy, seat_bottom, CHAIR_LEG_RADIUS * min(sx, sy)),
    ]


def l_sofa_parts(sx: float, sy: float, sz: float) -> list[Part]:
    """Two boxes in an L: one along the -y edge, one along the -x edge."""
    d = SOFA_DEPTH * min(sx, sy)
    return [
        _box("long", -sx / 2, sx / 2, -sy / 2, -sy / 2 + d, 0.0, sz),
        _box("short", -sx / 2, -sx / 2 + d, -sy / 2 + d, sy / 2, 0.0, sz),
    ]


def armchair_parts(sx: float, sy: float, sz: float) -> list[Part]:
    """A seat between two arms and a full-height back along the -x edge (facing +x)."""
    back = -sx / 2 + ARMCHAIR_BACK_THICKNESS * sx
    arm = ARMCHAIR_ARM_WIDTH * sy
    arm_top = ARMCHAIR_ARM_HEIGHT * sz
    return [
        _box("back", -sx / 2, back, -sy / 2, sy / 2, 0.0, sz),
        _box("seat", back, sx / 2, -sy / 2 + arm, sy / 2 - arm, 0.0, ARMCHAIR_SEAT_HEIGHT * sz),
        _box("arm_left", back, sx / 2, sy / 2 - arm, sy / 2, 0.0, arm_top),
        _box("arm_right", back, sx / 2, -sy / 2, -sy / 2 + arm, 0.0, arm_top),
    ]


PROP_BUILDERS: dict[str, Callable[[float, float, float], list[Part]]] = {
    "box": box_parts,
    "table": table_parts,
    "chair": chair_parts,
    "l_sofa": l_sofa_parts,
    "armchair": armchair_parts,
}


def obstacle_parts(obstacle: Obstacle) -> tuple[tuple[float, float], float, list[Part]]:
    """An obstacle's position (x, y; m), yaw (rad) and primitives in its own frame."""
    if isinstance(obstacle, Prop):
        return obstacle.position, obstacle.yaw_rad, PROP_BUILDERS[obstacle.type](*obstacle.size)
    if isinstance(obstacle, Cylinder):
        half = obstacle.height / 2
        part = Part("cylinder", "cylinder", (obstacle.radius, half), (0.0, 0.0, half))
        return obstacle.position, 0.0, [part]
    if isinstance(obstacle, Sphere):
        part = Part("sphere", "sphere", (obstacle.radius,), (0.0, 0.0, obstacle.z))
        return obstacle.position, 0.0, [part]
    if isinstance(obstacle, Wall):
        (x0, y0), (x1, y1) = obstacle.start, obstacle.end
        half = math.hypot(x1 - x0, y1 - y0) / 2
        t = obstacle.thickness / 2
        wall = _box("wall", -half, half, -t, t, 0.0, obstacle.height)
        return ((x0 + x1) / 2, (y0 + y1) / 2), math.atan2(y1 - y0, x1 - x0), [wall]
    raise TypeError(f"not an obstacle: {obstacle!r}")


def _n(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)


def _quat(yaw_rad: float) -> str:
    return _n(math.cos(yaw_rad / 2), 0, 0, math.sin(yaw_rad / 2))


def obstacle_xml(index: int, obstacle: Obstacle) -> list[str]:
    """The geoms of obstacle ``index``, named ``obstacle{index}_{type}[_{part}]``."""
    (px, py), yaw, parts = obstacle_parts(obstacle)
    c, s = math.cos(yaw), math.sin(yaw)
    material = _MATERIAL_OF[obstacle.type]
    geoms = []
    for part in parts:
        lx, ly, lz = part.centre
        name = f"{OBSTACLE_PREFIX}{index}_{obstacle.type}"
        if part.name != obstacle.type:
            name += f"_{part.name}"
        pos = _n(px + c * lx - s * ly, py + s * lx + c * ly, lz)
        geoms.append(
            f'<geom name="{name}" type="{part.shape}" size="{_n(*part.size)}" pos="{pos}" '
            f'quat="{_quat(yaw)}" material="{material}"/>'
        )
    return geoms


def tag_cells(params: SimParams) -> tuple[int, int]:
    """The tag's side in cells, black border included, and the plate's side in cells."""
    cells = tag_dictionary().markerSize + 2  # the data bits and a one-cell black border
    return cells, cells + 2 * params.tag_margin_cells


def tag_texture(tag_id: int, params: SimParams) -> np.ndarray:
    """The plate's image (grey levels): tag ``tag_id`` and its white margin, ``tag_cell_px``
    pixels a cell, row 0 at the top of the printed face."""
    cells, _ = tag_cells(params)
    side = cells * params.tag_cell_px
    marker = cv2.aruco.generateImageMarker(tag_dictionary(), tag_id, side, borderBits=1)
    margin = params.tag_margin_cells * params.tag_cell_px
    return cv2.copyMakeBorder(marker, *(margin,) * 4, cv2.BORDER_CONSTANT, value=255)


def tag_xml(target: Target, params: SimParams, name: str = "") -> str:
    """A tag plate (:func:`tag_name`): a thin box whose +x face carries the texture; that face's
    centre is at ``target.position`` (the box centre sits half a thickness behind it). Its side
    is the declared size times ``tag_scale`` (1: printed as declared)."""
    cells, plate_cells = tag_cells(params)
    half_side = target.size * params.tag_scale * plate_cells / cells / 2  # realism: as printed
    t = params.tag_thickness_m / 2
    yaw = target.yaw_rad
    x, y, z = target.position
    centre = _n(x - t * math.cos(yaw), y - t * math.sin(yaw), z)
    return (
        f'<geom name="{tag_name(name)}" type="box" group="{TAG_GROUP}" contype="0" '
        f'conaffinity="0" size="{_n(t, half_side, half_side)}" pos="{centre}" '
        f'quat="{_quat(yaw)}" material="{tag_name(name)}"/>'
    )


def scene_reach_m(scenario: Scenario) -> float:
    """How far from the world's origin anything of the scene lies (m): the robots' starts, the
    tags and every obstacle's primitives."""
    reach = max(
        max(math.hypot(*e.start.pose[:2]), math.hypot(*e.target.position[:2]))
        for e in scenario.robots
    )
    for obstacle in scenario.obstacles:
        (px, py), _, parts = obstacle_parts(obstacle)
        for part in parts:
            lx, ly, _ = part.centre
            size = math.hypot(*part.size[:2]) if part.shape == "box" else part.size[0]
            reach = max(reach, math.hypot(px, py) + math.hypot(lx, ly) + size)
    return reach


def floor_size(scenario: Scenario, params: SimParams) -> str:
    """The floor plane's MJCF size: infinite (``floor_margin_m = 0``), or a square reaching
    ``floor_margin_m`` beyond everything in the scene. MuJoCo draws an infinite plane as a grid
    out to the far clip: on llvmpipe that is most of a frame's cost."""
    if params.floor_margin_m == 0:
        return _n(0, 0, FLOOR_GRID_M)
    half = scene_reach_m(scenario) + params.floor_margin_m
    return _n(half, half, FLOOR_GRID_M)


def scene_xml(scenario: Scenario, robot: Robot, params: SimParams) -> str:
    """The scene's MJCF document. With one robot it includes :data:`ROBOT_FILE` and
    :data:`TAG_FILE`; with several, it includes each robot's tag texture (``tag_NAME.png``)
    and :func:`build_model` attaches the robots."""
    obstacles = [g for i, o in enumerate(scenario.obstacles) for g in obstacle_xml(i, o)]
    materials = "\n    ".join(
        f'<material name="{name}" rgba="{rgba}" specular="0.1"/>'
        for name, rgba in MATERIALS.items()
    )
    names = [e.name for e in scenario.robots]
    tags = "\n    ".join(
        f'<texture name="{tag_name(n)}" type="2d" file="{tag_name(n)}.png"/>\n    '
        f'<material name="{tag_name(n)}" texture="{tag_name(n)}" specular="0" shininess="0"/>'
        for n in names
    )
    plates = "\n    ".join(tag_xml(e.target, params, e.name) for e in scenario.robots)
    body = "\n    ".join(obstacles)
    body_bit = robot_mjcf.BODY_BIT  # obstacles touch the robot's footprint body only
    robots = (  # several: attached by build_model, whose compiler settings they keep
        '<compiler angle="radian" autolimits="true"/>'
        if scenario.several
        else f'<include file="{ROBOT_FILE}"/>'
    )
    return f"""<mujoco model="{scenario.name}">
  {robots}
  <option timestep="{_n(params.physics_timestep_s)}" integrator="implicitfast"/>
  <visual>
    <global offwidth="{robot.camera_width_px}" offheight="{robot.camera_height_px}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight {HEADLIGHT}/>
  </visual>
  <default>
    <geom group="{OBSTACLE_GROUP}" contype="{body_bit}" conaffinity="{body_bit}"/>
  </default>
  <asset>
    {tags}
    <texture name="floor" type="2d" builtin="checker" width="64" height="64"
             rgb1="0.62 0.62 0.6" rgb2="0.56 0.56 0.54"/>
    <material name="floor" texture="floor" texrepeat="1 1" texuniform="true"/>
    {materials}
  </asset>
  <worldbody>
    <light {TOP_LIGHT} castshadow="false"/>
    <geom name="{FLOOR_GEOM}" type="plane" size="{floor_size(scenario, params)}" material="floor"
          group="{FLOOR_GROUP}"
          contype="{robot_mjcf.FLOOR_BIT}" conaffinity="{robot_mjcf.FLOOR_BIT}"/>
    {body}
    {plates}
  </worldbody>
</mujoco>
"""


def scene_assets(scenario: Scenario, robot: Robot, params: SimParams) -> dict[str, bytes]:
    """The files the scene includes: the robot's MJCF (one robot) and each tag's texture."""
    assets = {}
    for entry in scenario.robots:
        ok, png = cv2.imencode(".png", tag_texture(entry.target.id, params))
        if not ok:
            raise RuntimeError("cv2.imencode failed on the tag's texture")
        assets[f"{tag_name(entry.name)}.png"] = png.tobytes()
    if not scenario.several:
        assets[ROBOT_FILE] = robot_mjcf.robot_xml(robot, params).encode()
    return assets


def build_model(scenario: Scenario, robot: Robot, params: SimParams) -> mujoco.MjModel:
    """The compiled MuJoCo model of the scenario's world with each robot at the origin."""
    xml, assets = scene_xml(scenario, robot, params), scene_assets(scenario, robot, params)
    if not scenario.several:
        return mujoco.MjModel.from_xml_string(xml, assets=assets)
    spec = mujoco.MjSpec.from_string(xml, assets=assets)
    for entry in scenario.robots:
        child = mujoco.MjSpec.from_string(robot_mjcf.robot_xml(robot, params))
        child.geom(robot_mjcf.FOOTPRINT_GEOM).group = ROBOT_SHELL_GROUP
        spec.attach(child, prefix=robot_prefix(entry.name), frame=spec.worldbody.add_frame())
    return spec.compile()
