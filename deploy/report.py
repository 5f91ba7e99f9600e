"""``report.png``: a run as one picture (the thesis' Figs. 30-33): a top-down map (obstacles,
tag, goal pose, the path coloured by the active controller with the heading along it, O_s
along the path, the obstacle returns the controllers saw, laser and depth apart) over a
timeline of d(O_s), the mixer's state (named), v, ω, θ_p and the corner error that arrival is
judged on."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from common import params as params_mod
from common.robot import Robot
from common.topics import MIXER_STATES
from deploy.record import RETURN_CELL_M, Record
from services.mixer.model import PARAMS_FILE as MIXER_PARAMS_FILE
from services.mixer.model import MixerParams
from sim_bridge.scenario import Scenario
from sim_bridge.world import obstacle_parts

CONTROLLER_COLOURS = {  # every MixerOutput.controller: a path segment left out is a lie
    "ibvs": "tab:blue",
    "spiral": "tab:orange",
    "search": "tab:purple",
    "gap": "tab:pink",
    "stale": "tab:red",
    "stop": "tab:gray",
}
OBSTACLE_COLOUR = "#8c6d4f"
RETURN_COLOURS = {
    "laser": "0.35",
    "depth": "tab:cyan",
    "leg tops": "tab:olive",
}  # the record's returns, by source
HEADING_EVERY_S = 2.0  # an arrow of the base's heading along the path this often
HEADING_ARROW_M = 0.3
MAP_MIN_SPAN_M = 3.0
MAP_MARGIN_M = 0.3


def draw_obstacles(ax: Any, scenario: Scenario) -> None:
    """Each obstacle's primitives as their footprints on the floor."""
    for obstacle in scenario.obstacles:
        (px, py), yaw, parts = obstacle_parts(obstacle)
        c, s = math.cos(yaw), math.sin(yaw)
        for part in parts:
            lx, ly, _ = part.centre
            cx, cy = px + c * lx - s * ly, py + s * lx + c * ly
            if part.shape == "box":
                hx, hy = part.size[0], part.size[1]
                corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
                world = corners @ np.array([[c, s], [-s, c]]) + (cx, cy)
                ax.add_patch(
                    Polygon(world, closed=True, fc=OBSTACLE_COLOUR, ec="k", lw=0.5, alpha=0.6)
                )
            else:
                ax.add_patch(
                    Circle((cx, cy), part.size[0], fc=OBSTACLE_COLOUR, ec="k", lw=0.5, alpha=0.6)
                )


def draw_tag(ax: Any, scenario: Scenario) -> None:
    t = scenario.target
    yaw = t.yaw_rad
    x, y = t.position[0], t.position[1]
    half = t.size / 2
    ax.plot(
        [x - half * math.sin(yaw), x + half * math.sin(yaw)],
        [y + half * math.cos(yaw), y - half * math.cos(yaw)],
        color="k",
        lw=3,
    )
    ax.annotate(
        "",
        (x + 0.4 * math.cos(yaw), y + 0.4 * math.sin(yaw)),
        (x, y),
        arrowprops={"arrowstyle": "->", "color": "k"},
    )
    ax.text(x, y + half + 0.1, f"tag {t.id}", ha="center", fontsize=8)


def draw_goal(ax: Any, scenario: Scenario, robot: Robot) -> None:
    """The goal base pose (from the tag and the standoff): where arrival should leave it."""
    x, y, yaw = scenario.target.goal_base_pose(robot)
    ax.add_patch(
        Circle((x, y), robot.footprint_radius_m, fill=False, ec="tab:green", ls=":", lw=1.2)
    )
    ax.annotate(
        "",
        (x + HEADING_ARROW_M * math.cos(yaw), y + HEADING_ARROW_M * math.sin(yaw)),
        (x, y),
        arrowprops={"arrowstyle": "->", "color": "tab:green"},
    )
    ax.plot([], [], color="tab:green", ls=":", label="goal pose")


def draw_returns(ax: Any, record: Record) -> None:
    """The obstacle returns the controllers saw, one dot a cell: the laser's (its nearest
    obstacle's) and the head camera's depth, apart."""
    for source, cells in record.returns.items():
        if cells:
            xy = (np.array(sorted(cells), float) + 0.5) * RETURN_CELL_M
            ax.scatter(
                xy[:, 0],
                xy[:, 1],
                s=2,
                marker="s",
                color=RETURN_COLOURS[source],
                label=f"{source} returns",
                zorder=2,
            )


def _controllers_at(times: np.ndarray, record: Record) -> list[str]:
    if not record.status:
        return ["ibvs"] * len(times)
    status_t = np.array([row[0] for row in record.status])
    index = np.clip(np.searchsorted(status_t, times, side="right") - 1, 0, len(status_t) - 1)
    return [record.status[i][2] for i in index]


def draw_path(ax: Any, record: Record, robot: Robot) -> None:
    if not record.truth:
        return
    truth = np.array([row[:5] for row in record.truth])
    t, x, y = truth[:, 0], truth[:, 1], truth[:, 2]
    controllers = _controllers_at(t, record)
    for name, colour in CONTROLLER_COLOURS.items():
        mask = np.array([c == name for c in controllers])
        if mask.any():
            ax.plot(
                np.where(mask, x, np.nan), np.where(mask, y, np.nan), color=colour, lw=2, label=name
            )
    for i, label in ((0, "start"), (len(truth) - 1, "end")):
        ax.add_patch(
            Circle(
                (x[i], y[i]),
                robot.footprint_radius_m,
                fill=False,
                ec="k",
                ls="--" if i else "-",
                lw=0.8,
                label=label,
            )
        )
    every = max(1, int(np.searchsorted(t, t[0] + HEADING_EVERY_S)))
    yaw = truth[::every, 3]
    ax.quiver(
        x[::every],
        y[::every],
        np.cos(yaw),
        np.sin(yaw),
        angles="xy",
        scale_units="xy",
        scale=1 / HEADING_ARROW_M,
        width=0.003,
        color="k",
        alpha=0.6,
        zorder=4,
    )
    if record.centers:
        centers = np.array(record.centers)
        centers = centers[np.isfinite(centers[:, 1])]
        index = np.clip(np.searchsorted(t, centers[:, 0]), 0, len(t) - 1)
        yaw = truth[index, 3]
        ox = x[index] + centers[:, 1] * np.cos(yaw + centers[:, 2])
        oy = y[index] + centers[:, 1] * np.sin(yaw + centers[:, 2])
        ax.scatter(ox, oy, s=4, color="tab:red", label="O_s", zorder=3)


def draw_timeline(axes: Any, record: Record, arrive_px: float) -> None:
    ax_d, ax_state, ax_cmd, ax_pan, ax_err = axes
    if record.centers:
        centers = np.array(record.centers)
        ax_d.plot(centers[:, 0], centers[:, 1], color="tab:red")
    ax_d.set_ylabel("d(O_s) (m)")
    if record.status:
        ax_state.step(
            [row[0] for row in record.status],
            [row[1] for row in record.status],
            where="post",
            color="tab:purple",
        )
    ax_state.set_ylabel("state")
    ax_state.set_yticks(list(MIXER_STATES), [f"{k} {n}" for k, n in MIXER_STATES.items()])
    ax_state.tick_params(axis="y", labelsize=7)
    if record.commands:
        commands = np.array(record.commands)
        ax_cmd.plot(commands[:, 0], commands[:, 1], label="v (m/s)")
        ax_cmd.plot(commands[:, 0], commands[:, 2], label="ω (rad/s)")
        ax_cmd.legend(loc="upper right", fontsize=7)
    ax_cmd.set_ylabel("command")
    if record.truth:
        truth = np.array([row[:5] for row in record.truth])
        ax_pan.plot(truth[:, 0], np.degrees(truth[:, 4]), color="tab:green")
    ax_pan.set_ylabel("θ_p (°)")
    if record.status:
        errors = np.array([(row[0], row[4]) for row in record.status], float)
        ax_err.plot(errors[:, 0], errors[:, 1], color="tab:brown")
        ax_err.set_yscale("log")
    ax_err.axhline(arrive_px, color="tab:green", ls="--", lw=0.8, label=f"{arrive_px:g} px")
    ax_err.legend(loc="upper right", fontsize=7)
    ax_err.set_ylabel("corner error (px)")
    ax_err.set_xlabel("sim time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)


def _frame_map(ax: Any, span_m: float, margin_m: float) -> None:
    """Equal scales, the data plus a margin, and at least ``span_m`` of y so that a straight
    path still shows its surroundings."""
    ax.autoscale_view()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    middle, half = (y0 + y1) / 2, max(y1 - y0, span_m) / 2
    ax.set_xlim(x0 - margin_m, x1 + margin_m)
    ax.set_ylim(middle - half - margin_m, middle + half + margin_m)
    ax.set_aspect("equal", adjustable="box")


def write_report(
    path: Path, scenario: Scenario, record: Record, result: dict[str, Any], robot: Robot
) -> None:
    report_figure(scenario, record, result, robot).savefig(path, bbox_inches="tight")


def report_figure(
    scenario: Scenario, record: Record, result: dict[str, Any], robot: Robot
) -> Figure:
    """The report as a figure: the map (the first axes) over the timeline."""
    mixer = params_mod.load(MixerParams, MIXER_PARAMS_FILE, profile=result["profile"])
    fig = Figure(figsize=(10, 13.5), dpi=100)  # no pyplot: no global state, no display
    grid = fig.add_gridspec(7, 1, height_ratios=[4, 1, 1, 1, 1, 1, 0.1], hspace=0.45)
    ax_map = fig.add_subplot(grid[0])
    draw_obstacles(ax_map, scenario)
    draw_returns(ax_map, record)
    draw_tag(ax_map, scenario)
    draw_goal(ax_map, scenario, robot)
    draw_path(ax_map, record, robot)
    _frame_map(ax_map, MAP_MIN_SPAN_M, MAP_MARGIN_M)
    ax_map.grid(alpha=0.3)
    ax_map.set_xlabel("x (m)")
    ax_map.set_ylabel("y (m)")
    if ax_map.get_legend_handles_labels()[0]:
        ax_map.legend(loc="upper left", fontsize=8)
    ax_map.set_title(_title(scenario, result, mixer), fontsize=10)
    timeline = [fig.add_subplot(grid[i]) for i in range(1, 6)]
    for ax in timeline[1:]:
        ax.sharex(timeline[0])
    draw_timeline(timeline, record, mixer.arrive_px)
    return fig


def _title(scenario: Scenario, result: dict[str, Any], mixer: MixerParams) -> str:
    """What ran, how it ended, and what "arrived" means: the tag's corners, not the base's
    pose, whose error is given beside."""
    ttg = result.get("time_to_goal_s")
    clearance = result["min_clearance_m"]
    pose_m, pose_deg = result.get("final_pose_error_m"), result.get("final_pose_error_deg")
    lines = [
        f"{scenario.name} — {result['criterion']}, {result['profile']} profile, "
        f"{result['clock']}: {result['outcome']}"
        + (f" in {ttg:.1f} s" if ttg else "")
        + f"; path {result['path_length_m']:.2f} m, min clearance "
        + (f"{clearance:.2f} m" if clearance is not None else "-"),
        f"arrival means every tag corner within {mixer.arrive_px:g} px of s* for "
        f"{mixer.arrive_hold_s:g} s; the base's final pose error "
        + (f"{pose_m:.2f} m, {pose_deg:.1f}°" if pose_m is not None else "-"),
    ]
    return "\n".join(lines)
