"""``reactive-nav scene NAME|FILE --out DIR``: draw a scenario before running it.

Writes ``top.png``, a top-down map (the obstacles' footprints, darker where the laser's plane
cuts them; the robot's footprint and heading at the start and at the goal; the tag and the way
it faces; the laser's returns from the start pose), and ``camera.png``, the head camera's view
from the start pose with the detected tag corners drawn and numbered in the detector's order.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import mujoco
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from common import camera, params
from common.robot import load_robot
from services.detector.detection import (
    PARAMS_FILE,
    DetectorParams,
    detect_tag,
    draw_corners,
    make_detector,
    to_gray,
)
from sim_bridge import robot as robot_mjcf
from sim_bridge.params import load_sim_params
from sim_bridge.rooms import placement_problems
from sim_bridge.scenario import ScenarioError, load_scenario
from sim_bridge.sim import Simulation

log = logging.getLogger(__name__)
MARGIN_M = 0.8  # around everything drawn on the map
CUT_COLOUR, ABOVE_COLOUR = "#4a5a75", "#b9c3d6"
ROBOT_COLOUR, GOAL_COLOUR, TAG_COLOUR, LASER_COLOUR = "#1f77b4", "#2ca02c", "#000000", "#d62728"


def geom_outline(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray | float:
    """A geom's footprint on the floor: the (4, 2) corners of a box (its yaw only), or the
    radius (m) of a cylinder or sphere centred at its position."""
    if int(model.geom_type[geom]) == int(mujoco.mjtGeom.mjGEOM_BOX):
        hx, hy, _ = model.geom_size[geom]
        rotation = data.geom_xmat[geom].reshape(3, 3)[:2, :2]
        corners = np.array([[hx, hy], [hx, -hy], [-hx, -hy], [-hx, hy]])
        return data.geom_xpos[geom][:2] + corners @ rotation.T
    return float(model.geom_size[geom][0])


def geom_height(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[float, float]:
    """The lowest and highest z (m) of an upright box, cylinder or sphere."""
    z = data.geom_xpos[geom][2]
    half_height_index = {int(mujoco.mjtGeom.mjGEOM_BOX): 2, int(mujoco.mjtGeom.mjGEOM_CYLINDER): 1}
    half = model.geom_size[geom][half_height_index.get(int(model.geom_type[geom]), 0)]
    return z - half, z + half


def draw_obstacles(ax: Axes, sim: Simulation) -> None:
    m, d = sim.model, sim.data
    laser_z = sim.robot.laser_z_m
    for name in sim.obstacle_geoms:
        g = m.geom(name).id
        low, high = geom_height(m, d, g)
        cut = low <= laser_z <= high
        style = {
            "facecolor": CUT_COLOUR if cut else ABOVE_COLOUR,
            "edgecolor": "#333333",
            "linewidth": 0.6,
            "zorder": 3 if cut else 2,
        }
        outline = geom_outline(m, d, g)
        if isinstance(outline, float):
            ax.add_patch(Circle(tuple(d.geom_xpos[g][:2]), outline, **style))
        else:
            ax.add_patch(Polygon(outline, closed=True, **style))


def draw_robot(ax: Axes, x: float, y: float, yaw: float, radius: float, **style) -> None:
    """The footprint circle and a heading arrow."""
    colour = style.pop("color")
    ax.add_patch(Circle((x, y), radius, fill=False, color=colour, linewidth=1.5, **style))
    ax.arrow(
        x, y, radius * math.cos(yaw), radius * math.sin(yaw), color=colour, width=0.02, zorder=5
    )


def draw_tag(ax: Axes, sim: Simulation) -> None:
    target = sim.scenario.target
    corners = camera.tag_corners_world(np.array(target.position), target.yaw_rad, target.size)
    ax.plot(corners[:2, 0], corners[:2, 1], color=TAG_COLOUR, linewidth=4, zorder=6)
    x, y, _ = target.position
    facing = 0.4 * target.size + 0.2
    ax.arrow(
        x,
        y,
        facing * math.cos(target.yaw_rad),
        facing * math.sin(target.yaw_rad),
        color=TAG_COLOUR,
        width=0.02,
        zorder=6,
    )
    ax.annotate(f"tag {target.id}", (x, y), textcoords="offset points", xytext=(6, 8))


def laser_points(sim: Simulation) -> np.ndarray:
    """The (N, 2) world points of the start scan's returns."""
    distance, _ = sim.laser_hits()
    site = sim.model.site(robot_mjcf.LASER_SITE).id
    r = sim.robot
    angles = r.laser_angle_min_rad + r.laser_angle_increment_rad * np.arange(r.laser_beams)
    hit = np.isfinite(distance)
    local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)[hit]
    world = sim.data.site_xpos[site] + distance[hit, None] * (
        local @ sim.data.site_xmat[site].reshape(3, 3).T
    )
    return world[:, :2]


def goal_pose(sim: Simulation) -> tuple[float, float, float]:
    """The base's pose at the goal: the camera at ``standoff`` from the tag, head centred."""
    target, r = sim.scenario.target, sim.robot
    cx, cy, _, heading = camera.goal_camera_pose(
        np.array(target.position), target.yaw_rad, target.standoff, r.camera_z_m
    )
    return cx - r.head_delta_m * math.cos(heading), cy - r.head_delta_m * math.sin(heading), heading


def obstacle_extents(sim: Simulation) -> list[np.ndarray]:
    """Points (N, 2) that bound each obstacle geom's footprint."""
    extents = []
    for name in sim.obstacle_geoms:
        g = sim.model.geom(name).id
        outline = geom_outline(sim.model, sim.data, g)
        if isinstance(outline, float):
            outline = sim.data.geom_xpos[g][:2] + outline * np.array([[-1, -1], [1, 1]])
        extents.append(outline)
    return extents


def top_view(sim: Simulation, path: Path) -> None:
    """Write the top-down map of ``sim``'s scenario at its start state to ``path``."""
    radius = sim.robot.footprint_radius_m
    x, y, yaw = sim.truth().pose
    gx, gy, gyaw = goal_pose(sim)
    points = laser_points(sim)
    landmarks = np.array([[x, y], [gx, gy], sim.scenario.target.position[:2]])
    everything = np.vstack([points.reshape(-1, 2), landmarks, *obstacle_extents(sim)])
    low, high = everything.min(axis=0) - MARGIN_M, everything.max(axis=0) + MARGIN_M
    width, height = high - low
    fig = Figure(figsize=(10, min(8.0, max(3.5, 7.5 * height / width + 1.2))), dpi=120)
    ax = fig.add_subplot()
    draw_obstacles(ax, sim)
    draw_robot(ax, x, y, yaw, radius, color=ROBOT_COLOUR, label="robot (start)")
    draw_robot(ax, gx, gy, gyaw, radius, color=GOAL_COLOUR, linestyle="--", label="goal")
    draw_tag(ax, sim)
    if len(points):
        ax.scatter(*points.T, s=3, color=LASER_COLOUR, zorder=7, label="laser returns")
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal")
    ax.grid(True, linewidth=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{sim.scenario.name}: {sim.scenario.description}", fontsize=9, wrap=True)
    handles = [
        Polygon([[0, 0]], facecolor=CUT_COLOUR, label="obstacle at the laser's height"),
        Polygon([[0, 0]], facecolor=ABOVE_COLOUR, label="obstacle above it"),
    ]
    ax.legend(
        handles=[*ax.get_legend_handles_labels()[0], *handles],
        fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
    )
    fig.tight_layout()
    fig.savefig(path)


def camera_view(sim: Simulation) -> tuple[np.ndarray, np.ndarray | None]:
    """The head camera's RGB frame with the detected corners drawn, and the corners (4, 2)
    in pixels (None when the tag is not found), detected as services/detector does."""
    detector_params = params.load(DetectorParams, PARAMS_FILE)
    pixels = sim.render_image().to_array()
    corners = detect_tag(
        make_detector(detector_params), to_gray(pixels), detector_params, sim.scenario.target.id
    )
    if corners is None:
        return pixels.copy(), None
    return draw_corners(pixels, corners), corners


def write_views(scenario_name_or_file: str, out: Path) -> dict[str, object]:
    """Write ``top.png`` and ``camera.png`` of a scenario into ``out``; return what was
    written, the corners found, and what overlaps what (``check_placement``: a scene to look
    at is drawn all the same; ``run`` and ``up`` refuse it)."""
    scenario = load_scenario(scenario_name_or_file)
    problems = placement_problems(scenario, load_robot())
    out.mkdir(parents=True, exist_ok=True)
    with Simulation(scenario, load_robot(), load_sim_params()) as sim:
        top = out / "top.png"
        top_view(sim, top)
        image, corners = camera_view(sim)
        cam = out / "camera.png"
        cv2.imwrite(str(cam), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return {"top": top, "camera": cam, "corners": corners, "problems": problems}


def main(argv: Sequence[str], command: str = "scene") -> int:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description="Draw a scenario: top.png (top-down map) and camera.png (head camera).",
    )
    parser.add_argument("scenario", help="a catalogue name or a scenario file (TOML)")
    parser.add_argument("--out", type=Path, help="output folder (default: out/scene/NAME)")
    args = parser.parse_args(list(argv))
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = args.out or Path("out") / "scene" / Path(args.scenario).stem
    try:
        written = write_views(args.scenario, out)
    except ScenarioError as exc:
        log.error("reactive-nav %s: %s", command, exc)
        return 2
    found = "found" if written["corners"] is not None else "NOT found"
    log.info("wrote %s and %s (tag %s)", written["top"], written["camera"], found)
    for problem in written["problems"]:
        log.warning("%s: run and up refuse it: %s", args.scenario, problem)
    return 0
