"""The sim's cost per control tick (docs/performance.md: a 640x480 frame in a few ms with
shadows off and no multisampling; a fraction of a ms for 666 rays): medians over a run of the
armchair scene."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from common.robot import load_robot
from sim_bridge.params import load_sim_params
from sim_bridge.scenario import load_scenario
from sim_bridge.sim import Simulation

BENCH_SCENE = "armchair"
BENCH_CMD = (0.3, 0.2)  # v (m/s), ω (rad/s): the robot moves, so every frame differs


def _ms(call: Callable[[], object]) -> float:
    start = time.perf_counter()
    call()
    return (time.perf_counter() - start) * 1e3


def bench_tick(n_ticks: int = 300) -> dict[str, float]:
    """Median milliseconds of one control tick's physics (actuation and every MuJoCo step),
    one laser scan and one camera frame, over ``n_ticks`` ticks."""
    times: dict[str, list[float]] = {"physics": [], "laser": [], "render": []}
    with Simulation(load_scenario(BENCH_SCENE), load_robot(), load_sim_params()) as sim:
        sim.render_image()  # the renderer's first frame pays for its setup
        for _ in range(n_ticks):
            sim.set_cmd_vel(*BENCH_CMD)
            times["physics"].append(_ms(sim.advance))
            times["laser"].append(_ms(sim.cast_scan))
            times["render"].append(_ms(sim.render_image))
    return {name: statistics.median(values) for name, values in times.items()}
