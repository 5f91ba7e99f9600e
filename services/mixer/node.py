"""mixer: NS/ibvs/cmd, NS/spiral/cmd, NS/joint_states, NS/spiral/center, NS/spiral/nbObst,
NS/ibvs/vf and NS/scan_fused (its guard and way checks: laser processing's obstacle picture,
the laser's returns with the head camera's depth where it fuses them) →
NS/mobile_base_controller/cmd_vel, NS/head_controller/command, NS/mix/mode and NS/mix/status,
at rate_hz (thesis §3.2, App. F; docs/design.md#mixer). Realtime: on its own timer; lockstep:
once per tick, with that tick's joint states and the image and scan chains' outputs of their
declared latency before it (docs/design.md#lockstep).

A tick whose computation fails (counted in the node's ``failed``) publishes a stop for that
tick instead: zero cmd_vel and the head held at its measured angle, as for a stale input, and
the last mode, so the sim never steps on, nor waits out its deadline on, the last command while
nobody decides the next one (its base would keep driving), and lockstep goes on. No status is
published for it: nothing was decided."""

from __future__ import annotations

import argparse
import logging
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from common import params as params_mod
from common.goal import load_target
from common.lockstep import EVERY_TICK, IMAGE_CHAIN, SCAN_CHAIN, every_tick
from common.messages import (
    NS_PER_S,
    Float32MultiArray,
    Header,
    Int32,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    LaserScan,
    MixStatus,
    Time,
    Twist,
)
from common.node import Node, Service, add_target_arg, restore_defaults, run_service
from common.odometry import Odometry
from common.robot import load_robot
from common.topics import MODE_IBVS
from services.mixer.compose import active_behaviours, step
from services.mixer.guard import scan_points
from services.mixer.leave import stuck_on_circle
from services.mixer.model import (
    PARAMS_FILE,
    Goal,
    LaserSight,
    MixerInputs,
    MixerParams,
    MixerState,
)
from services.spiral.law import PARAMS_FILE as SPIRAL_PARAMS_FILE
from services.spiral.law import SpiralParams

log = logging.getLogger(__name__)
INPUTS = (
    "ibvs_cmd",
    "spiral_cmd",
    "spiral_center",
    "nb_obst",
    "joint_states",
    "vf",
    "scan_fused",
)
COMMANDS = ("ibvs_cmd", "spiral_cmd")


def inputs_of(params: MixerParams) -> tuple[str, ...]:
    """The keys the mixer reads: with ``take_the_gap``, the laser's own scan too (it tells a
    robot come into a gap from furniture unseen before: services/mixer/gap.py)."""
    return (*INPUTS, "scan") if params.take_the_gap else INPUTS


def add_args(parser: argparse.ArgumentParser) -> None:
    add_target_arg(parser)
    parser.add_argument(
        "--spiral-set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="the spiral's overrides, for its α* (as given to the spiral)",
    )


@dataclass
class Latest:
    """The latest of each input, and the stamps of the sensor samples behind them."""

    ibvs_cmd: np.ndarray | None = None
    spiral_cmd: np.ndarray | None = None
    center: tuple[float, float] = (math.nan, math.nan)
    n_obstacles: int = 0
    head_pan: float = 0.0
    features: np.ndarray | None = None
    visible: bool = False
    odometry: Odometry | None = None
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    laser: LaserSight | None = None  # the laser's own scan (take_the_gap only)
    scan_stamp_ns: int = -1  # of the spiral command in hand: the scan it came from
    image_stamp_ns: int = -1  # of the IBVS command in hand: the image it came from
    state: MixerState = field(default_factory=MixerState)
    mode: int = MODE_IBVS  # the last mode published
    stale_inputs: list[str] = field(default_factory=list)  # the stale ones, as logged


def build(node: Node, params: MixerParams, args: argparse.Namespace) -> None:
    robot = load_robot()
    target = load_target(args.target)
    spiral = params_mod.load(SpiralParams, SPIRAL_PARAMS_FILE, args.spiral_set, args.profile)
    goal = Goal(
        target.reference_features(robot),
        robot.camera_f_px,
        math.radians(spiral.alpha_star_deg),
        target.size,
    )
    log.info(
        "behaviours: %s",
        ", ".join(active_behaviours(params, robot)) or "none (the thesis' laws alone)",
    )
    outputs = {
        name: node.publisher(name) for name in ("mix_mode", "mix_status", "head_command", "cmd_vel")
    }
    latest = Latest()
    heard: dict[str, tuple[int, float]] = {}  # input -> (latest stamp ns, its arrival, wall s)

    def on_ibvs(msg: Float32MultiArray) -> None:
        latest.ibvs_cmd = np.asarray(msg.data)
        latest.image_stamp_ns = msg.header.stamp.ns

    def on_spiral(msg: Float32MultiArray) -> None:
        latest.spiral_cmd = np.asarray(msg.data)
        latest.scan_stamp_ns = msg.header.stamp.ns

    def on_center(msg: Float32MultiArray) -> None:
        latest.center = (msg.data[0], msg.data[1])

    def on_count(msg: Int32) -> None:
        latest.n_obstacles = msg.data

    def on_joints(msg: JointState) -> None:
        latest.head_pan = msg.position_of(robot.head_pan_joint)
        latest.odometry = Odometry(
            msg.position_of(robot.wheel_left_joint), msg.position_of(robot.wheel_right_joint)
        )

    def on_laser(msg: LaserScan) -> None:
        latest.points = scan_points(
            msg.ranges,
            msg.angle_min,
            msg.angle_increment,
            msg.range_min,
            msg.range_max,
            robot.laser_x_m,
        )

    def on_raw_laser(msg: LaserScan) -> None:
        latest.laser = LaserSight(
            np.asarray(msg.ranges, float), msg.angle_min, msg.angle_increment, msg.range_max
        )

    def on_features(msg: Float32MultiArray) -> None:
        s = np.asarray(msg.data)
        latest.visible = bool(np.all(np.isfinite(s)))
        if latest.visible:
            latest.features = s

    def stale(now_ns: int) -> bool:
        """An input older than ``input_timeout_s`` (or never heard once the clock ran that
        long): its stage died or hangs, and the robot must stop. Its age is counted on the sim
        clock and on the wall clock since it arrived: the clock comes through the same queue
        as the inputs, so a mixer that lags its queue by seconds, or whose inputs stopped with
        the clock, would find them fresh by the sim clock alone. Never in lockstep, where the
        tick waits for its inputs."""
        if node.lockstep or params.input_timeout_s <= 0:
            return False
        limit_ns = round(params.input_timeout_s * NS_PER_S)
        wall_s = node.monotonic()

        def too_old(topic: str) -> bool:
            if topic not in heard:
                return now_ns > limit_ns
            stamp_ns, arrived_s = heard[topic]
            return now_ns - stamp_ns > limit_ns or wall_s - arrived_s > params.input_timeout_s

        old = sorted(topic for topic in inputs_of(params) if too_old(topic))
        say_stale(now_ns, old)
        return bool(old)

    def say_stale(now_ns: int, old: list[str]) -> None:
        """Log when inputs go stale and when they are fresh again (transitions only)."""
        if old == latest.stale_inputs:
            return
        if old:
            log.warning(
                "inputs stale at t=%.3f s: %s; commanding zero", now_ns / NS_PER_S, ", ".join(old)
            )
        else:
            log.info("inputs fresh again at t=%.3f s", now_ns / NS_PER_S)
        latest.stale_inputs = old

    def new_episode() -> None:
        """The sim restarted: forget every input, the state machine's latches (arrived,
        target lost, the tag's track, the goal pose) and the stamps heard."""
        restore_defaults(latest)
        heard.clear()

    def dt_s() -> float:
        return node.clock.period_ns / NS_PER_S if node.lockstep else params.period_s

    def publish_commands(header: Header, head_target: float, v: float, omega: float) -> None:
        # The commands first: the sim (in lockstep) waits for them to take its next step.
        point = JointTrajectoryPoint([head_target, 0.0], [], Time.from_s(dt_s()))
        outputs["head_command"].put(
            JointTrajectory(header, [robot.head_pan_joint, robot.head_tilt_joint], [point])
        )
        outputs["cmd_vel"].put(Twist.planar(header, v, omega))
        outputs["mix_mode"].put(Int32(header, latest.mode))

    def tick() -> None:
        if latest.odometry is None:
            return  # no joint state yet: the head's angle is unknown, send nothing
        stamp_ns = node.tick_ns
        inputs = MixerInputs(
            stamp_ns / NS_PER_S,
            latest.ibvs_cmd,
            latest.spiral_cmd,
            latest.center,
            latest.n_obstacles,
            latest.head_pan,
            latest.features,
            latest.visible,
            latest.odometry,
            latest.points,
            dt_s(),
            stale(stamp_ns),
            latest.laser,
        )
        before = latest.state
        latest.state, out = step(before, inputs, params, goal, robot)
        left = before.state == 2 and out.state == 3
        if left and stuck_on_circle(before.circle, inputs.points, inputs.t_s, params):
            log.info(
                "stuck at t=%.3f s: %.0f s on the circle within %.2f m of a free place; left",
                inputs.t_s,
                params.stuck_window_s,
                params.stuck_radius_m,
            )
        needs_before, needs = before.leaves.needs_m, latest.state.leaves.needs_m
        if needs is not None and needs != needs_before:
            log.info(
                "a loop at t=%.3f s: the circle is left again only nearer the goal than %.2f m",
                inputs.t_s,
                needs,
            )
        latest.mode = out.mode
        header = Header.at(stamp_ns)
        publish_commands(header, out.head_target, out.v, out.omega)
        outputs["mix_status"].put(
            MixStatus(
                header,
                out.state,
                params.criterion,
                out.controller,
                out.arrived,
                out.target_lost,
                latest.center[0],
                out.corner_error_px,
                out.guard,
                latest.scan_stamp_ns,
                latest.image_stamp_ns,
            )
        )

    def stop_tick() -> None:
        """The failed tick's safe output (see the module's docstring)."""
        if latest.odometry is not None:
            publish_commands(Header.at(node.tick_ns), latest.head_pan, 0.0, 0.0)

    def hear(topic: str, stamp_ns: int) -> None:
        heard[topic] = (stamp_ns, node.received_s)

    handlers = {
        "ibvs_cmd": on_ibvs,
        "spiral_cmd": on_spiral,
        "spiral_center": on_center,
        "nb_obst": on_count,
        "joint_states": on_joints,
        "vf": on_features,
        "scan_fused": on_laser,
    }
    needs = {
        "joint_states": EVERY_TICK,
        "ibvs_cmd": IMAGE_CHAIN,
        "vf": IMAGE_CHAIN,
        "spiral_cmd": SCAN_CHAIN,
        "spiral_center": SCAN_CHAIN,
        "nb_obst": SCAN_CHAIN,
        "scan_fused": SCAN_CHAIN,
    }
    if "scan" in inputs_of(params):
        handlers["scan"] = on_raw_laser
        needs["scan"] = SCAN_CHAIN
    for topic, handler in handlers.items():
        node.on(topic, handler)
        node.on(topic, lambda msg, topic=topic: hear(topic, msg.header.stamp.ns))
    node.on_new_episode(new_episode)
    node.trigger(
        tick,
        fallback=stop_tick,
        topics=COMMANDS,  # realtime: at once on a new command too (latency), not only the timer
        period_s=params.period_s,
        when=every_tick,
        needs=needs,
    )


SERVICE = Service("mixer", __doc__, MixerParams, PARAMS_FILE, build, add_args)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
