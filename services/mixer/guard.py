"""The last-resort guard (docs/design.md#mixer-commands), in the manner of Nav2's Collision Monitor
stop zone: no
forward motion that would bring the robot's footprint, plus a margin, onto a point the laser
sees, within the distance the base needs to stop; and, since the laser sees only ±110° ahead,
no reversing further than a bounded distance into what it cannot see. Pure, no I/O.

Frames: robot frame x forward, y left (m), origin at the base centre.
"""

from __future__ import annotations

import math

import numpy as np

from common.robot import Robot
from services.mixer.model import MixerParams

ARC_SAMPLES = 8  # positions checked along the stopping arc


def scan_points(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    laser_x_m: float,
) -> np.ndarray:
    """The (N, 2) returns of a scan in the robot frame, the laser ``laser_x_m`` ahead."""
    r = np.asarray(ranges, float)
    theta = angle_min + angle_increment * np.arange(r.size)
    valid = np.isfinite(r) & (r > range_min) & (r < range_max)
    r, theta = r[valid], theta[valid]
    return np.column_stack([r * np.cos(theta) + laser_x_m, r * np.sin(theta)])


def stopping_distance_m(v_mps: float, accel_mps2: float, latency_s: float) -> float:
    """How far the base runs at ``v_mps`` before it stands: the reaction, then braking."""
    return v_mps * latency_s + v_mps * v_mps / (2 * accel_mps2)


def reverse_speed_limit_mps(room_m: float, accel_mps2: float, latency_s: float) -> float:
    """The highest speed at which the base still stops within ``room_m``: the root of
    :func:`stopping_distance_m` (v·latency + v²/(2·accel) = room)."""
    if room_m <= 0:
        return 0.0
    return accel_mps2 * (math.sqrt(latency_s * latency_s + 2 * room_m / accel_mps2) - latency_s)


def arc_positions(distance_m: float, v_mps: float, omega_radps: float) -> np.ndarray:
    """(K, 2) base centres along the arc of curvature ω/v, up to ``distance_m`` ahead."""
    s = np.linspace(0.0, distance_m, ARC_SAMPLES + 1)[1:]
    curvature = omega_radps / v_mps
    if abs(curvature) < 1e-9:
        return np.column_stack([s, np.zeros_like(s)])
    heading = curvature * s
    return np.column_stack([np.sin(heading) / curvature, (1 - np.cos(heading)) / curvature])


def forward_blocked(
    points: np.ndarray,
    v_mps: float,
    omega_radps: float,
    radius_m: float,
    margin_m: float,
    accel_mps2: float,
    latency_s: float,
) -> bool:
    """Whether moving forward at (v, ω) would bring the footprint (``radius_m`` + ``margin_m``)
    onto one of ``points`` before the base can stop. Moving away from a point already that
    near is allowed, so a robot next to an obstacle can still leave it."""
    if v_mps <= 0 or len(points) == 0:
        return False
    reach = radius_m + margin_m
    distance = max(stopping_distance_m(v_mps, accel_mps2, latency_s), margin_m)
    ahead = arc_positions(distance, v_mps, omega_radps)
    now = np.hypot(points[:, 0], points[:, 1])
    later = np.hypot(points[None, :, 0] - ahead[:, None, 0], points[None, :, 1] - ahead[:, None, 1])
    closing = later < now[None, :]
    return bool(np.any((later < reach) & closing))


def in_corridor(d: float, theta: float, half_width_m: float, length_m: float) -> bool:
    """Whether the point at (d, θ) lies in the corridor ahead: within ``half_width_m`` of the
    heading line, in front of the base and nearer than ``length_m``; none without a finite
    point (NaN: no obstacle)."""
    if not (math.isfinite(d) and math.isfinite(theta)):
        return False
    x, y = d * math.cos(theta), d * math.sin(theta)
    return x > 0 and abs(y) < half_width_m and d < length_m


def way_clear(points: np.ndarray, end: tuple[float, float], half_width_m: float) -> bool:
    """Whether no return of ``points`` (N, 2, robot frame) lies on the straight way from the
    base centre to ``end``: within ``half_width_m`` of that segment's line, between its ends."""
    length = math.hypot(*end)
    if length == 0:
        return True
    ux, uy = end[0] / length, end[1] / length
    along = points[:, 0] * ux + points[:, 1] * uy
    beside = points[:, 1] * ux - points[:, 0] * uy
    return not bool(np.any((along > 0) & (along < length) & (np.abs(beside) < half_width_m)))


def corridor_clear(points: np.ndarray, half_width_m: float, length_m: float) -> bool:
    """Whether no return of ``points`` lies in the corridor ahead: within ``half_width_m`` of
    the heading line, in front of the base and less than ``length_m`` forward."""
    return way_clear(points, (length_m, 0.0), half_width_m)


def guarded(
    v: float,
    omega: float,
    points: np.ndarray,
    reversed_m: float,
    dt_s: float,
    params: MixerParams,
    robot: Robot,
) -> tuple[float, bool, float]:
    """(v, whether the guard changed it, the distance reversed since): the guard (``guard``,
    ``guard_*``) on the command the base gets, after the limits. Forward: none onto a laser
    return within the stopping distance (:func:`forward_blocked`). Backward, where the laser is
    blind: at most ``guard_reverse_m`` beyond where the base last drove forward to, at a speed
    it can stop from within what is left; driving forward gives that room back."""
    blocked = forward_blocked(
        points,
        v,
        omega,
        robot.footprint_radius_m,
        params.guard_margin_m,
        robot.max_linear_accel_mps2,
        params.guard_latency_s,
    )
    if blocked:
        return 0.0, True, reversed_m
    room = max(params.guard_reverse_m - reversed_m, 0.0)
    slowest = -reverse_speed_limit_mps(room, robot.max_linear_accel_mps2, params.guard_latency_s)
    slowest = max(slowest, -room / dt_s)  # nor further than the room within this tick
    limited = max(v, slowest)
    return limited, limited != v, max(reversed_m - limited * dt_s, 0.0)
