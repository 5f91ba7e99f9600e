"""``reactive-nav bench [--json FILE]`` (``make bench``): the figures of docs/performance.md,
printed as a table and written as JSON. Times in milliseconds; medians and percentiles over many
calls, never a single timing (the machine is shared). Benchmark figures for people to read and
compare: nothing here passes or fails.

Sections: each stage's pure algorithm; one sim tick; one Zenoh hop between two processes and the
scan throughput; the real pipeline's scan→cmd_vel and image→cmd_vel latencies in realtime; the
lockstep real-time factor with one process per service, composed (every service, or the
controllers beside the sim) and recording a bag; peak memory per process;
and the wall time of the whole suite (``--no-suite`` to skip it: it takes minutes).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from common import params
from common.camera import corners_to_features
from common.liveliness import Liveliness
from common.messages import NS_PER_S, Header, Image, LaserScan, Twist
from common.odometry import Odometry
from common.robot import load_robot
from common.topics import liveliness_key
from deploy import bench_hop
from deploy.launch import endpoint, free_port, router_config
from deploy.run import RunConfig, run_scenario
from deploy.suite import run_suite, scenarios_of
from services.detector.detection import (
    PARAMS_FILE as DETECTOR_FILE,
)
from services.detector.detection import (
    DetectorParams,
    detect_tag,
    make_detector,
    to_gray,
)
from services.ibvs.law import PARAMS_FILE as IBVS_FILE
from services.ibvs.law import IbvsParams, ibvs_command
from services.laser_processing.bench import bench as bench_laser
from services.laser_processing.depth import PointMemory, fold_depth, fused_ranges
from services.laser_processing.leg_tops import fold_leg_tops
from services.laser_processing.processing import load_params as load_laser_params
from services.mixer.compose import step
from services.mixer.model import PARAMS_FILE as MIXER_FILE
from services.mixer.model import Goal, MixerInputs, MixerParams, MixerState
from services.spiral.law import PARAMS_FILE as SPIRAL_FILE
from services.spiral.law import SpiralParams, head_omega, latch, spiral_omega
from sim_bridge.bench import bench_tick
from sim_bridge.params import load_sim_params
from sim_bridge.rooms import load_room_params, write_rooms
from sim_bridge.scenario import catalogue, load_scenario
from sim_bridge.sim import Simulation

BENCH_SCENE = "armchair"
DEPTH_SCENE = "table"  # its top in the head camera's view from the start
CALLS = 1000
DEPTH_CALLS = 200
HOP_COUNT = 500
HOP_PERIOD_S = 0.01  # between rounds of (twist, scan, image): no queueing in the figures
MATCH_POLL_S = 0.01
THROUGHPUT_S = 2.0
START_TIMEOUT_S = 60.0
TARGETS = {  # issue 5's and issue 12's targets on this 2-core machine, for the table
    "laser_processing_ms": "<= 0.3 median",
    "laser_worst_case_ms": "< 67 (the scan period) median",
    "laser_seed_ratio": ">= 50",
    "depth_scan_ms": "<= 2 median (issue 19)",
    "leg_tops_ms": "<= 2 median (as the depth scan)",
    "detector_ms": "<= 5 median",
    "scan_to_cmd_ms": "<= 5 p99 (issue 12)",
    "image_to_cmd_ms": "<= 10 p99",
    "gateway_scan_ms": "<= 1 median (issue 15)",
    "gateway_image_ms": "<= 1 median (issue 15)",
    "lockstep_rtf": ">= 6 (issue 12)",
    "lockstep_rtf_composed": ">= 10 (issue 12)",
    "lockstep_rtf_recording": "~ lockstep_rtf (issue 14: recording must not slow a run)",
    "lockstep_rtf_controllers_composed": ">= 10 (issue 12, either composition)",
    "scan_to_cmd_ms_controllers_composed": "<= 5 p99 (issue 12, either deployment)",
    "image_to_cmd_ms_controllers_composed": "<= 10 p99",
    "lockstep_cpu_s_per_sim_s": "(the launcher's router and recorder not counted)",
    "suite_wall_s": "<= 240 (issue 12)",
    "suite_wall_s_composed": "<= 240 (suite --compose --jobs N+1)",
    "rooms100_wall_s": "<= 900 (issue 12)",
}


def timed(call: Callable[[], object], n: int = CALLS) -> dict[str, float]:
    """{median, p99} (ms) of ``n`` calls."""
    call()
    samples = []
    for _ in range(n):
        start = time.perf_counter()
        call()
        samples.append((time.perf_counter() - start) * 1e3)
    return {
        "median": round(statistics.median(samples), 4),
        "p99": round(float(np.percentile(samples, 99)), 4),
    }


def bench_depth_scan() -> dict[str, float]:
    """laser processing's depth scan on the sim's depth image of the catalogue ``table`` (its
    top in view): the returns into the base frame, the memory (carried and thinned), the
    virtual scan and the fusion with a scan, once per frame as the node does it."""
    robot = load_robot()
    laser = load_laser_params()
    with Simulation(load_scenario(DEPTH_SCENE), robot, load_sim_params(), depth=True) as sim:
        tick = sim.sample()
    depth, scan = tick.depth.to_array(), tick.scan
    wheels = Odometry(0.0, 0.0)

    def frame() -> None:
        _, points = fold_depth(PointMemory(), depth, 0.0, 0.0, wheels, robot, laser)
        fused_ranges(scan.ranges, points, robot, scan.range_max)

    return timed(frame, DEPTH_CALLS)


def bench_leg_tops() -> dict[str, float]:
    """laser processing's leg tops on the sim's scan of the catalogue ``table`` from its start
    (four legs in view): the posts, their pairs' edges, the memory (carried and thinned, in
    steady state: already holding this scan's edges) and the fusion with the scan."""
    robot = load_robot()
    laser = load_laser_params()
    with Simulation(load_scenario(DEPTH_SCENE), robot, load_sim_params(), camera=False) as sim:
        scan = sim.sample().scan
    wheels = Odometry(0.0, 0.0)
    args = (scan.ranges, scan.angle_min, scan.angle_increment)
    memory, _, _ = fold_leg_tops(PointMemory(), *args, 0.0, wheels, robot, laser)

    def frame() -> None:
        _, now, remembered = fold_leg_tops(memory, *args, 0.0, wheels, robot, laser)
        fused_ranges(scan.ranges, np.concatenate([now, remembered]), robot, scan.range_max)

    return timed(frame, DEPTH_CALLS)


def bench_detector() -> dict[str, dict[str, float]]:
    """decode + grey + detect + features on a rendered 640×480 frame of the bench scene: in
    steady state (searching near the last corners first) and on the whole frame."""
    robot = load_robot()
    with Simulation(load_scenario(BENCH_SCENE), robot, load_sim_params()) as sim:
        payload = sim.render_image().encode()
    p = params.load(DetectorParams, DETECTOR_FILE)
    detector = make_detector(p)
    image = Image.decode(payload)
    previous = detect_tag(detector, to_gray(image.to_array(), image.encoding), p, 0)

    def once(last: np.ndarray | None) -> None:
        frame = Image.decode(payload)
        corners = detect_tag(detector, to_gray(frame.to_array(), frame.encoding), p, 0, last)
        corners_to_features(corners, robot.camera_f_px, robot.camera_cx_px, robot.camera_cy_px)

    return {
        "tracking": timed(lambda: once(previous), 300),
        "full_frame": timed(lambda: once(None), 300),
    }


def bench_gateway() -> dict[str, dict[str, float]]:
    """ros2_gateway's work per message (issue 15): a robot's CDR to our msgpack for a scan and
    an image, our command to CDR; the hop itself is the same as any other."""
    from common import ros2  # rosbags: only here

    robot = load_robot()
    header = Header.at(NS_PER_S, "base_laser_link")
    scan = LaserScan(
        header,
        robot.laser_angle_min_rad,
        robot.laser_angle_max_rad,
        robot.laser_angle_increment_rad,
        0.0,
        1 / robot.laser_rate_hz,
        robot.laser_range_min_m,
        robot.laser_range_max_m,
        np.random.default_rng(0).uniform(0.5, 5, robot.laser_beams).astype(np.float32),
        np.zeros(0, np.float32),
    )
    pixels = np.random.default_rng(0).integers(
        0, 255, (robot.camera_height_px, robot.camera_width_px, 3), np.uint8
    )
    image = Image.from_array(header, pixels)
    scan_cdr, image_cdr = ros2.serialize(scan), ros2.serialize(image)
    twist = Twist.planar(header, 0.3, 0.1)
    return {
        "gateway_scan_ms": timed(lambda: ros2.deserialize(scan_cdr, LaserScan).encode()),
        "gateway_image_ms": timed(lambda: ros2.deserialize(image_cdr, Image).encode()),
        "gateway_cmd_vel_ms": timed(lambda: ros2.serialize(Twist.decode(twist.encode()))),
    }


def bench_laws() -> dict[str, dict[str, float]]:
    """One step of the spiral (base and head laws), of IBVS and of the mixer."""
    robot = load_robot()
    spiral = params.load(SpiralParams, SPIRAL_FILE)
    law = latch(spiral, 2.0)
    ibvs = params.load(IbvsParams, IBVS_FILE)
    s = np.array([-0.2, 0.25, -0.2, -0.15, 0.2, -0.15, 0.2, 0.25])
    s_star = s * 1.5
    mixer = params.load(MixerParams, MIXER_FILE)
    goal = Goal(s_star, robot.camera_f_px, math.pi / 2, 0.5)
    points = np.column_stack([np.linspace(1, 3, 400), np.linspace(-1, 1, 400)])
    inputs = MixerInputs(
        1.0,
        np.array([0.2, 0.1, 0.0]),
        np.array([0.2, 0.3, 0.1]),
        (1.2, 0.3),
        1,
        0.1,
        s,
        True,
        Odometry(1.0, 2.0),
        points,
    )

    def spiral_step() -> None:
        omega = spiral_omega(1.2, 0.8, law)
        head_omega(0.1, 0.2, law.v, omega, spiral.lambda_head, robot.head_delta_m, 2.0)

    return {
        "spiral_ms": timed(spiral_step),
        "ibvs_ms": timed(lambda: ibvs_command(s, s_star, 0.1, robot.head_delta_m, ibvs, 0.5)),
        "mixer_ms": timed(lambda: step(MixerState(), inputs, mixer, goal, robot)),
    }


def _percentiles(values: list[float]) -> dict[str, float]:
    return {
        "p50": round(float(np.percentile(values, 50)), 4),
        "p99": round(float(np.percentile(values, 99)), 4),
    }


def bench_hops() -> dict[str, Any]:
    """One hop between two processes (peers introduced by a router, as the pipeline's
    services are): this process publishes, ``deploy.bench_hop`` receives."""
    namespace = f"bench_{uuid.uuid4().hex[:8]}"
    connect = endpoint(free_port())
    robot = load_robot()
    with Simulation(load_scenario(BENCH_SCENE), robot, load_sim_params()) as sim:
        scan, image = sim.cast_scan(), sim.render_image()
    with (
        zenoh.open(router_config(connect)) as router,
        zenoh.open(bench_hop.peer_config(connect)) as session,
    ):
        liveliness = Liveliness(router, namespace)
        far = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "deploy.bench_hop",
                "--connect",
                connect,
                "--namespace",
                namespace,
                "--count",
                str(HOP_COUNT),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        if liveliness.wait_for(["bench_hop"], START_TIMEOUT_S):
            far.kill()
            raise RuntimeError("the bench's subscriber did not start")
        block = zenoh.CongestionControl.BLOCK
        pubs = {
            kind: session.declare_publisher(
                bench_hop.key(namespace, kind), congestion_control=block, express=True
            )
            for kind in (*bench_hop.KINDS, bench_hop.THROUGHPUT)
        }
        messages = {
            "twist": lambda ns: Twist.planar(Header.at(ns), 0.2, 0.1),
            "scan": lambda ns: _restamped(scan, ns),
            "image": lambda ns: Image(
                Header.at(ns), image.height, image.width, image.encoding, 0, image.step, image.data
            ),
        }
        _wait_matched(pubs.values())
        for _ in range(HOP_COUNT + 20):
            for kind, make in messages.items():
                pubs[kind].put(make(time.monotonic_ns()).encode())
            time.sleep(HOP_PERIOD_S)
        payload = _restamped(scan, 0).encode()
        end = time.monotonic() + THROUGHPUT_S
        while time.monotonic() < end:
            pubs[bench_hop.THROUGHPUT].put(payload)
        token = session.liveliness().declare_token(liveliness_key(namespace, "bench_end"))
        out, _ = far.communicate(timeout=START_TIMEOUT_S)
        token.undeclare()
        liveliness.close()
    result = json.loads(out)
    return {
        "hop_ms": {kind: _percentiles(v) for kind, v in result["latency_ms"].items()},
        "scan_msgs_per_s": round(result["scan_msgs_per_s"] or 0.0, 1),
    }


def _wait_matched(publishers) -> None:
    """Until every publisher has its subscriber (the peers' link is up), within a bound."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while not all(p.matching_status.matching for p in publishers):
        if time.monotonic() > deadline:
            raise RuntimeError("the bench's subscriber never matched")
        time.sleep(MATCH_POLL_S)


def _restamped(scan: LaserScan, stamp_ns: int) -> LaserScan:
    return LaserScan(
        Header.at(stamp_ns),
        scan.angle_min,
        scan.angle_max,
        scan.angle_increment,
        scan.time_increment,
        scan.scan_time,
        scan.range_min,
        scan.range_max,
        scan.ranges,
        scan.intensities,
    )


def bench_pipeline(out: Path) -> dict[str, Any]:
    """The real processes on the bench scene: realtime latencies and lockstep real-time
    factors, with one process per service, with every service composed in one process, and
    with the controllers composed beside the sim's own process; peak memory."""

    def run(name: str, **config: Any) -> dict[str, Any]:
        namespace = f"bench_{name}_{uuid.uuid4().hex[:6]}"
        return run_scenario(
            RunConfig(
                BENCH_SCENE, out / name, namespace=namespace, progress=False, report=False, **config
            )
        )

    runs = {
        "realtime": run("realtime", clock="realtime"),
        "realtime_controllers": run(
            "realtime_controllers", clock="realtime", compose="controllers"
        ),
        "lockstep": run("lockstep"),
        "lockstep_no_depth": run("lockstep_no_depth", overrides=["sim.depth_camera=false"]),
        "lockstep_recording": run("lockstep_recording", record=True),
        "composed": run("composed", compose="all"),
        "composed_controllers": run("composed_controllers", compose="controllers"),
    }
    lockstep = runs["lockstep"]

    def same_outcome(name: str) -> bool:
        ran = runs[name]
        return (lockstep["outcome"], lockstep["time_to_goal_s"]) == (
            ran["outcome"],
            ran["time_to_goal_s"],
        )

    latency = runs["realtime"]["latency_ms"]
    latency_controllers = runs["realtime_controllers"]["latency_ms"]
    return {
        "scan_to_cmd_ms": _drop_n(latency["scan_to_cmd"]),
        "image_to_cmd_ms": _drop_n(latency["image_to_cmd"]),
        "scan_to_cmd_ms_controllers_composed": _drop_n(latency_controllers["scan_to_cmd"]),
        "image_to_cmd_ms_controllers_composed": _drop_n(latency_controllers["image_to_cmd"]),
        "stage_latency_ms": {k: _drop_n(v) for k, v in latency.items()},
        "lockstep_rtf": lockstep["real_time_factor"],
        "lockstep_rtf_no_depth": runs["lockstep_no_depth"]["real_time_factor"],
        "lockstep_rtf_recording": runs["lockstep_recording"]["real_time_factor"],
        "lockstep_rtf_composed": runs["composed"]["real_time_factor"],
        "lockstep_rtf_controllers_composed": runs["composed_controllers"]["real_time_factor"],
        "same_outcome_recording": same_outcome("lockstep_recording"),
        "same_outcome_composed": same_outcome("composed"),
        "same_outcome_controllers_composed": same_outcome("composed_controllers"),
        "lockstep_cpu_s_per_sim_s": cpu_per_sim_s(lockstep),
        "lockstep_cpu_s_per_sim_s_composed": cpu_per_sim_s(runs["composed"]),
        "lockstep_cpu_s_per_sim_s_controllers_composed": cpu_per_sim_s(
            runs["composed_controllers"]
        ),
        "rss_mb": lockstep["rss_mb"],
        "rss_mb_composed": runs["composed"]["rss_mb"],
        "rss_mb_controllers_composed": runs["composed_controllers"]["rss_mb"],
        "outcomes": {name: (r["outcome"], r["time_to_goal_s"]) for name, r in runs.items()},
    }


def cpu_per_sim_s(run: dict[str, Any]) -> dict[str, float] | None:
    """A run's CPU time per second of sim time, per process and in all (``total``): the work a
    sim second costs, which, unlike the real-time factor, the machine's load hardly changes;
    on 2 cores, lockstep can run at most 2 / total times real time."""
    if not run["cpu_s"] or not run["sim_time_s"]:
        return None
    per_process = {name: round(cpu / run["sim_time_s"], 3) for name, cpu in run["cpu_s"].items()}
    return {**per_process, "total": round(sum(run["cpu_s"].values()) / run["sim_time_s"], 3)}


def _drop_n(figures: dict[str, float] | None) -> dict[str, float] | None:
    return None if figures is None else {k: v for k, v in figures.items() if k != "n"}


SUITE_JOBS = 2  # each lockstep pipeline keeps about one core busy; this machine has 2
# composed, a run costs a third less CPU (lockstep_cpu_s_per_sim_s): one run more at a time
COMPOSED_EXTRA_JOBS = 1


def bench_suite(out: Path, jobs: int, compose: str | None = None) -> float:
    start = time.monotonic()
    run_suite(
        catalogue(),
        ["fixed", "prediction"],
        ["default"],
        "lockstep",
        out,
        jobs=jobs,
        compose=compose,
    )
    return round(time.monotonic() - start, 1)


ROOMS_SEED = 1  # the rooms docs/results.md evaluates on
ROOMS_SAMPLE = 20  # of its 100: room i is the same whatever the count (seed and index)
ROOMS_FULL = 100


def bench_rooms(out: Path, count: int, jobs: int, compose: str | None = None) -> dict[str, Any]:
    """The wall time of the first ``count`` rooms of seed 1 (distance prediction, default
    profile), and from it the estimate for the 100 that docs/results.md runs."""
    write_rooms(count, ROOMS_SEED, out / "rooms", load_robot(), load_room_params())
    start = time.monotonic()
    run_suite(
        scenarios_of(out / "rooms"),
        ["prediction"],
        ["default"],
        "lockstep",
        out / "runs",
        jobs=jobs,
        rooms=out / "rooms",
        compose=compose,
    )
    wall_s = time.monotonic() - start
    return {
        "rooms": count,
        "wall_s": round(wall_s, 1),
        "rooms100_estimate_s": round(wall_s * ROOMS_FULL / count, 1),
    }


def table(figures: dict[str, Any]) -> str:
    lines = [f"{'figure':<38} {'value':<52} target"]
    for name, value in figures.items():
        text = json.dumps(value) if not isinstance(value, str) else value
        lines.append(f"{name:<38} {text:<52} {TARGETS.get(name, '')}")
    return "\n".join(lines)


def main(argv: Sequence[str], command: str = "bench") -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument("--json", type=Path, help="write the figures here too")
    parser.add_argument("--no-suite", action="store_true", help="skip the suite's wall time")
    parser.add_argument(
        "--suite-jobs",
        type=int,
        default=SUITE_JOBS,
        metavar="N",
        help=f"the suite's runs at a time (default {SUITE_JOBS}: one per core here)",
    )
    parser.add_argument(
        "--rooms",
        type=int,
        default=ROOMS_SAMPLE,
        metavar="N",
        help=f"after the suite, the first N rooms of seed {ROOMS_SEED} for the estimate of the "
        f"100 rooms' wall time (default {ROOMS_SAMPLE}; 0: skip)",
    )
    parser.add_argument(
        "--no-pipeline",
        action="store_true",
        help="only the pure stages, the sim tick and the transport",
    )
    args = parser.parse_args(list(argv))
    figures: dict[str, Any] = {}
    figures.update(bench_laser())
    figures["depth_scan_ms"] = bench_depth_scan()
    figures["leg_tops_ms"] = bench_leg_tops()
    detector = bench_detector()
    figures["detector_ms"] = detector["tracking"]
    figures["detector_full_frame_ms"] = detector["full_frame"]
    figures.update(bench_laws())
    figures.update(bench_gateway())
    figures["sim_tick_ms"] = {k: round(v, 3) for k, v in bench_tick().items()}
    figures.update(bench_hops())
    with tempfile.TemporaryDirectory(prefix="reactive-nav-bench-") as tmp:
        if not args.no_pipeline:
            figures.update(bench_pipeline(Path(tmp)))
        if not args.no_suite and not args.no_pipeline:
            figures["suite_wall_s"] = bench_suite(Path(tmp) / "suite", args.suite_jobs)
            composed_jobs = args.suite_jobs + COMPOSED_EXTRA_JOBS
            figures["suite_wall_s_composed"] = bench_suite(
                Path(tmp) / "suite_composed", composed_jobs, compose="all"
            )
            if args.rooms:  # the quicker way, as a sweep would run
                figures["rooms100_wall_s"] = {
                    **bench_rooms(Path(tmp) / "rooms", args.rooms, composed_jobs, compose="all"),
                    "jobs": composed_jobs,
                    "compose": "all",
                }
    print(table(figures))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
        print(f"written to {args.json}")
    return 0
