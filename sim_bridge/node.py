"""sim: the MuJoCo world as a service (docs/design.md#simulation). Subscribes
NS/mobile_base_controller/cmd_vel and
NS/head_controller/command; publishes NS/clock, NS/scan_raw, NS/xtion/rgb/image_raw (and, with
``depth_camera``, NS/xtion/depth_registered/image_raw at each scan), NS/joint_states and
NS/sim/truth, each stamped with the sim time it was sampled at. A scenario whose obstacles
overlap the robot's start, the goal pose or the tag is refused (exit 2, both named).

Clock (docs/design.md#clocks): *realtime* steps one control tick per control period of wall time
and applies
the latest commands; *lockstep* steps only once the mixer's commands for the current tick have
arrived, or after ``lockstep_deadline_s`` of wall time (a miss, counted in the truth). Either way
the clock starts only once every service named by ``--await`` is alive.

A lockstep sim that misses ``MISSES_IN_A_ROW_LIMIT`` deadlines in a row stops with an error
naming the stage that holds the ticks up (:func:`common.lockstep.holdup`, from the services'
info replies), rather than stepping one tick per deadline for hours behind a hung stage.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from collections.abc import Callable

from common.liveliness import Liveliness
from common.lockstep import holdup
from common.messages import JointTrajectory, Message, SimTruth, Twist
from common.node import Node, Service, query_infos, run_service
from common.robot import load_robot
from common.ros2_wire import ROBOT_TOPICS
from sim_bridge.params import PARAMS_FILE, SimParams
from sim_bridge.render import RenderWorker
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import load_scenario
from sim_bridge.sim import Simulation, Tick
from sim_bridge.truth import STILL_MPS, STILL_RADPS

log = logging.getLogger(__name__)

ROS2_NODE_NAME = "tiago_sim"  # the sim as a ROS 2 robot: its node, as `ros2 node list` shows it
MISSES_IN_A_ROW_LIMIT = 50  # lockstep: deadlines missed in a row that end the run (a stalled stage)
INFO_TIMEOUT_S = 2.0  # to wait for the services' info replies


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, metavar="NAME|FILE")
    parser.add_argument(
        "--await",
        dest="await_services",
        nargs="*",
        default=[],
        metavar="SERVICE",
        help="services that must be alive before the clock starts (their liveliness tokens)",
    )


class Commands:
    """The stamps (ns) of the latest commands, for lockstep's wait."""

    def __init__(self) -> None:
        self.cmd_vel_ns = -1
        self.head_ns = -1
        self.twists = 0  # Twists taken (a ROS 2 robot's: they carry no stamp)

    def arrived_for(self, tick_ns: int) -> Callable[[], bool]:
        return lambda: self.cmd_vel_ns >= tick_ns and self.head_ns >= tick_ns

    def missing(self, node: Node, tick_ns: int) -> list[str]:
        """The keys of the commands for ``tick_ns`` that have not arrived."""
        stamps = {"cmd_vel": self.cmd_vel_ns, "head_command": self.head_ns}
        return [node.key(topic) for topic, ns in stamps.items() if ns < tick_ns]


def publishers_of(infos: dict[str, dict]) -> dict[str, str]:
    """key -> the service that publishes it, from the services' info replies."""
    return {key: name for name, info in infos.items() for key in info.get("publishes", [])}


def build(
    node: Node, params: SimParams, args: argparse.Namespace
) -> Callable[[threading.Event], None]:
    scenario = load_scenario(args.scenario)
    robot = load_robot()
    check_placement(scenario, robot)
    sim = Simulation(
        scenario, robot, params, depth=params.depth_camera, defer_render=params.render_worker
    )
    commands = Commands()
    # Realtime, the robot's loop never waits on the network (a cut link would freeze it, its
    # cmd_vel timeout with it): what cannot be sent is dropped. Lockstep loses nothing.
    drop = not node.lockstep
    out: dict[str, Callable[[Message], None]] = {
        name: node.publisher(name, drop_when_congested=drop).put
        for name in ("clock", "scan", "image", "joint_states", "truth")
    }
    if params.depth_camera:
        out["depth"] = node.publisher("depth", drop_when_congested=drop).put
    command_watch = CommandWatch(robot.cmd_vel_timeout_s)
    robot_link = Ros2Robot(node, params, out) if params.ros2 != "off" else None
    period_ns = round(params.control_period_s * 1e9)
    worker = (
        RenderWorker(
            sim.model,
            robot,
            lambda kind, image: out[kind](image),
            depth=params.depth_camera,
            slots=params.render_slots,
            drop_when_busy=not node.lockstep,
            params=params,
        )
        if params.render_worker
        else None
    )

    def on_cmd_vel(msg: Twist) -> None:
        stamp_s = None  # a ROS 2 Twist has no stamp: its age counts from its arrival
        if robot_link is None:
            stamp_s = msg.header.stamp.s
            if stamp_s > sim.time_s + params.control_period_s:
                raise ValueError(  # dropped and counted: not a command of this episode's
                    f"stamped {stamp_s:.3f} s, ahead of the sim's clock ({sim.time_s:.3f} s)"
                )
        clamped = sim.set_cmd_vel(msg.linear.x, msg.angular.z, stamp_s)
        if clamped is not None:
            node.clamped.clamp(node.key("cmd_vel"), clamped)
        if robot_link is None:
            commands.cmd_vel_ns = msg.header.stamp.ns
        else:  # the mixer sends one a tick, from tick 0
            commands.cmd_vel_ns = commands.twists * period_ns
            commands.twists += 1

    def on_head(msg: JointTrajectory) -> None:
        try:
            target = msg.target_of(robot.head_pan_joint)
        except ValueError:
            node.drops.drop(
                node.key("head_command"), ValueError(f"no {robot.head_pan_joint} in joint_names")
            )
            return
        clamped = sim.set_head_target(target, msg.points[0].time_from_start.s)
        if clamped is not None:
            node.clamped.clamp(node.key("head_command"), clamped)
        commands.head_ns = msg.header.stamp.ns

    def publish(tick: Tick) -> None:
        out["clock"](tick.clock)  # first: the reference of every stage's latency
        if tick.scan is not None:
            out["scan"](tick.scan)
        if tick.image is not None:
            out["image"](tick.image)
        if tick.depth is not None:
            out["depth"](tick.depth)
        if tick.frame is not None and worker is not None:
            worker.capture(sim.data, tick.frame)
        out["joint_states"](tick.joint_states)
        out["truth"](tick.truth)

    def stalled(waiting: list[str], publishers: dict[str, str]) -> str:
        """Why lockstep stalled, naming the stage that holds the ticks up."""
        infos = query_infos(node.session, node.namespace, INFO_TIMEOUT_S)
        stage, why = holdup(waiting, publishers, infos, params.lockstep_deadline_s)
        return (
            f"lockstep stalled: {MISSES_IN_A_ROW_LIMIT} deadlines of "
            f"{params.lockstep_deadline_s:g} s missed in a row; held up by "
            f"{stage or 'no stage'}: {why}"
        )

    def loop(stop: threading.Event) -> None:
        node.announce()
        liveliness = Liveliness(node.session, node.namespace)
        missing = liveliness.wait_for(
            args.await_services, params.await_timeout_s, give_up=stop.is_set
        )
        liveliness.close()
        if missing and not stop.is_set():
            sim.close()
            if worker is not None:
                worker.close()
            raise RuntimeError(
                f"not alive after {params.await_timeout_s:.0f} s: {', '.join(sorted(missing))}"
            )
        # Who publishes what, while every stage still answers: a frozen one cannot later.
        publishers = (
            publishers_of(query_infos(node.session, node.namespace, INFO_TIMEOUT_S))
            if node.lockstep
            else {}
        )
        log.info("clock starts (%s) with %s", node.clock_mode, scenario.name)
        tick = sim.sample()
        next_wall = time.monotonic()
        misses_in_a_row = 0
        try:
            while not stop.is_set():
                publish(tick)
                if node.lockstep:
                    deadline = time.monotonic() + params.lockstep_deadline_s
                    if node.dispatch(deadline, commands.arrived_for(tick.clock.ns)):
                        misses_in_a_row = 0
                    else:
                        sim.record_deadline_miss()
                        misses_in_a_row += 1
                        if misses_in_a_row >= MISSES_IN_A_ROW_LIMIT and not stop.is_set():
                            waiting = commands.missing(node, tick.clock.ns)
                            raise RuntimeError(stalled(waiting, publishers))
                else:
                    next_wall += params.control_period_s
                    node.dispatch(next_wall)
                    next_wall = max(next_wall, time.monotonic() - params.control_period_s)
                tick = sim.step()
                command_watch.check(sim, tick.truth)
        finally:
            if worker is not None:
                worker.close()
            if robot_link is not None:
                robot_link.close()
            sim.close()

    if robot_link is None:
        node.on("cmd_vel", on_cmd_vel)
        node.on("head_command", on_head)
    else:
        handlers = {"cmd_vel": on_cmd_vel, "head_command": on_head}
        robot_link.on_command = lambda name, msg: node.post(lambda: handlers[name](msg))
    return loop


class CommandWatch:
    """Logs when the base's command goes stale (the base brakes to a stop), when the base then
    stands still (its true velocity under :data:`~sim_bridge.truth.STILL_MPS` and
    ``STILL_RADPS``) and when commands come again, at their sim times: the sim's own account
    of a stop, which a cut network cannot lose."""

    def __init__(self, timeout_s: float) -> None:
        self._timeout_s = timeout_s
        self._stale = True
        self._still = True

    def check(self, sim: Simulation, truth: SimTruth) -> None:
        stale, stamp_s = sim.cmd_vel_stale()
        v, omega = truth.velocity
        if stale and not self._still and abs(v) < STILL_MPS and abs(omega) < STILL_RADPS:
            self._still = True
            log.info("base still at t=%.3f s", sim.time_s)
        if stale == self._stale:
            return
        self._stale = stale
        self._still = stale and self._still
        if stale:
            log.warning(
                "cmd_vel stale at t=%.3f s (the last counts from t=%.3f s; timeout %g s): "
                "the base stops",
                sim.time_s,
                stamp_s,
                self._timeout_s,
            )
        else:
            log.info("cmd_vel at t=%.3f s: the base follows it", sim.time_s)


class Ros2Robot:
    """The sim's robot topics as a ROS 2 robot's (``ros2``): its sensors put on ``out`` in
    place of our keys, its commands taken from the robot's keys (``on_command``)."""

    def __init__(self, node: Node, params: SimParams, out: dict[str, Callable[[Message], None]]):
        from common.ros2_link import RobotLink  # rosbags' typestores: only for a ROS 2 robot

        self.on_command: Callable[[str, Message], None] = lambda name, msg: None
        sensors = [t for t in ROBOT_TOPICS if t.from_robot]
        self.link = RobotLink(
            node.session,
            params.ros2_layout,
            ROS2_NODE_NAME,
            publishes=sensors,
            subscribes=[t for t in ROBOT_TOPICS if not t.from_robot],
            received=lambda topic, msg: self.on_command(topic.name, msg),
            malformed=lambda key, exc: node.post(lambda: node.drops.drop(key, exc)),
        )
        for topic in sensors:
            out[topic.name] = lambda msg, name=topic.name: self.link.put(name, msg)

    def close(self) -> None:
        self.link.close()


SERVICE = Service("sim", __doc__, SimParams, PARAMS_FILE, build, add_args)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
