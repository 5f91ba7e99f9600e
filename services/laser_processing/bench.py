"""Processing time of :func:`spiral_center` on a realistic scan, and its speed-up over the seed's
loops (the oracle port in ``tests/laser_processing/seed_port.py``, loaded by its path when the
tests are there).

The scan: robot.toml's laser (666 beams) facing an armchair-like 0.8 m box whose front is 2 m
ahead, before a wall 4.5 m ahead, exact ray casting.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from common.robot import Robot, load_robot
from services.laser_processing.processing import default_params, spiral_center

SEED_PORT = Path(__file__).resolve().parents[2] / "tests" / "laser_processing" / "seed_port.py"
# The seed's loops are some 50-100 times slower: time them on a tenth of the calls.
SEED_CALL_FRACTION = 10

Segment = tuple[tuple[float, float], tuple[float, float]]


def _box(center: tuple[float, float], size: tuple[float, float]) -> list[Segment]:
    (cx, cy), (hx, hy) = center, (size[0] / 2, size[1] / 2)
    corners = [(cx + hx, cy + hy), (cx - hx, cy + hy), (cx - hx, cy - hy), (cx + hx, cy - hy)]
    return [(corners[i - 1], corners[i]) for i in range(4)]


def bench_scan(robot: Robot) -> np.ndarray:
    """Ranges (m, float32 as a LaserScan carries them) of the benchmark scene; inf beyond the
    laser's range."""
    segments = [*_box((2.4, 0.1), (0.8, 0.8)), ((4.5, -4.0), (4.5, 4.0))]  # robot frame
    theta = np.arange(robot.laser_beams) * robot.laser_angle_increment_rad
    theta += robot.laser_angle_min_rad
    ux, uy = np.cos(theta), np.sin(theta)
    ranges = np.full(theta.size, np.inf)
    for (ax, ay), (bx, by) in segments:
        ex, ey = bx - ax, by - ay
        wx, wy = ax - robot.laser_x_m, ay
        den = ux * ey - uy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / den
            s = (wx * uy - wy * ux) / den
        hit = (den != 0) & (t > 0) & (s >= 0) & (s <= 1)
        ranges = np.where(hit, np.minimum(ranges, t), ranges)
    ranges[ranges > robot.laser_range_max_m] = np.inf
    return ranges.astype(np.float32)


def worst_case_scan(robot: Robot) -> np.ndarray:
    """Ranges of alternating returns, 1.0 and 1.5 m: every beam its own cluster, all of them to
    merge into one (the merge's worst case)."""
    return np.where(np.arange(robot.laser_beams) % 2 == 0, 1.0, 1.5).astype(np.float32)


def _times_ms(call: Callable[[], object], n_calls: int) -> np.ndarray:
    call()  # warm caches
    times = np.empty(n_calls)
    for i in range(n_calls):
        start = time.perf_counter()
        call()
        times[i] = time.perf_counter() - start
    return times * 1e3


def _seed_port() -> ModuleType | None:
    if not SEED_PORT.is_file():
        return None
    spec = importlib.util.spec_from_file_location("laser_seed_port", SEED_PORT)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench(n_calls: int = 1000) -> dict[str, Any]:
    """``{"laser_processing_ms": {"median", "p99"}, "laser_worst_case_ms": {"median", "p99"},
    "laser_seed_ratio": seed / ours}`` (medians; the ratio is None when the seed port is not
    there). The worst case is timed on a tenth of the calls."""
    robot = load_robot()
    ranges = bench_scan(robot)
    params = default_params()
    amin, inc = robot.laser_angle_min_rad, robot.laser_angle_increment_rad
    ours = _times_ms(lambda: spiral_center(ranges, amin, inc, params, robot.laser_x_m), n_calls)
    median = float(np.median(ours))
    worst = worst_case_scan(robot)
    worst_ms = _times_ms(
        lambda: spiral_center(worst, amin, inc, params, robot.laser_x_m),
        max(1, math.ceil(n_calls / SEED_CALL_FRACTION)),
    )
    ratio = None
    port = _seed_port()
    if port is not None:
        seed = _times_ms(
            lambda: port.seed_spiral_center(
                ranges,
                amin,
                inc,
                robot.laser_range_max_m,
                params.barycentre,
                params.barycentre_radius_m,
                params.split_at_dropouts,
            ),
            max(1, math.ceil(n_calls / SEED_CALL_FRACTION)),
        )
        ratio = float(np.median(seed)) / median
    return {
        "laser_processing_ms": {"median": median, "p99": float(np.percentile(ours, 99))},
        "laser_worst_case_ms": {
            "median": float(np.median(worst_ms)),
            "p99": float(np.percentile(worst_ms, 99)),
        },
        "laser_seed_ratio": ratio,
    }
