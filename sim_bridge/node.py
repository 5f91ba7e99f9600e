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
from collections.abc import Callable, Sequence

import zenoh

from common.liveliness import Liveliness
from common.lockstep import holdup
from common.messages import JointTrajectory, Message, SimTruth, Twist
from common.node import Node, Service, query_infos, run_service
from common.robot import load_robot
from common.ros2_wire import ROBOT_TOPICS
from sim_bridge.params import PARAMS_FILE, SimParams
from sim_bridge.render import RenderWorker
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import Scenario, load_scenario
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


class RobotIO:
    """One robot's side of the sim node: its publishers, its commands' handlers and stamps,
    its stale-command log and its render worker. A scene's one robot uses the sim's node; each
    robot of a ``[[robots]]`` scene a sibling node in ``NS/NAME`` (:meth:`Node.sibling`)."""

    def __init__(
        self,
        node: Node,
        sim: Simulation,
        index: int,
        params: SimParams,
        robot_link: Ros2Robot | None = None,
    ) -> None:
        self.node, self.sim, self.index, self.params = node, sim, index, params
        self.commands = Commands()
        # Realtime, the robot's loop never waits on the network (a cut link would freeze it,
        # its cmd_vel timeout with it): what cannot be sent is dropped. Lockstep loses nothing.
        drop = not node.lockstep
        self.out: dict[str, Callable[[Message], None]] = {
            name: node.publisher(name, drop_when_congested=drop).put
            for name in ("clock", "scan", "image", "joint_states", "truth")
        }
        if params.depth_camera:
            self.out["depth"] = node.publisher("depth", drop_when_congested=drop).put
        self.watch = CommandWatch(sim.robot.cmd_vel_timeout_s, node.namespace if index else "")
        self.robot_link = robot_link(node, params, self.out) if robot_link else None
        self.worker = (
            RenderWorker(
                sim.model,
                sim.robot,
                lambda kind, image: self.out[kind](image),
                depth=params.depth_camera,
                slots=params.render_slots,
                drop_when_busy=not node.lockstep,
                params=params,
                prefix=sim.prefixes[index],
            )
            if params.render_worker
            else None
        )
        if self.robot_link is None:
            node.on("cmd_vel", self.on_cmd_vel)
            node.on("head_command", self.on_head)
        else:
            handlers = {"cmd_vel": self.on_cmd_vel, "head_command": self.on_head}
            self.robot_link.on_command = lambda name, msg: node.post(lambda: handlers[name](msg))

    def on_cmd_vel(self, msg: Twist) -> None:
        sim, period_s = self.sim, self.params.control_period_s
        stamp_s = None  # a ROS 2 Twist has no stamp: its age counts from its arrival
        if self.robot_link is None:
            stamp_s = msg.header.stamp.s
            if stamp_s > sim.time_s + period_s:
                raise ValueError(  # dropped and counted: not a command of this episode's
                    f"stamped {stamp_s:.3f} s, ahead of the sim's clock ({sim.time_s:.3f} s)"
                )
        clamped = sim.set_cmd_vel(msg.linear.x, msg.angular.z, stamp_s, self.index)
        if clamped is not None:
            self.node.clamped.clamp(self.node.key("cmd_vel"), clamped)
        commands = self.commands
        if self.robot_link is None:
            commands.cmd_vel_ns = msg.header.stamp.ns
        else:  # the mixer sends one a tick, from tick 0
            commands.cmd_vel_ns = commands.twists * self.params.control_period_ns
            commands.twists += 1

    def on_head(self, msg: JointTrajectory) -> None:
        pan_joint = self.sim.robot.head_pan_joint
        try:
            target = msg.target_of(pan_joint)
        except ValueError:
            self.node.drops.drop(
                self.node.key("head_command"), ValueError(f"no {pan_joint} in joint_names")
            )
            return
        clamped = self.sim.set_head_target(target, msg.points[0].time_from_start.s, self.index)
        if clamped is not None:
            self.node.clamped.clamp(self.node.key("head_command"), clamped)
        self.commands.head_ns = msg.header.stamp.ns

    def publish(self, tick: Tick) -> None:
        out = self.out
        out["clock"](tick.clock)  # first: the reference of every stage's latency
        if tick.scan is not None:
            out["scan"](tick.scan)
        if tick.image is not None:
            out["image"](tick.image)
        if tick.depth is not None:
            out["depth"](tick.depth)
        if tick.frame is not None and self.worker is not None:
            self.worker.capture(self.sim.data, tick.frame)
        out["joint_states"](tick.joint_states)
        out["truth"](tick.truth)

    def missing(self, tick_ns: int) -> list[str]:
        """The keys of this robot's commands for ``tick_ns`` that have not arrived."""
        return self.commands.missing(self.node, tick_ns)

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
        if self.robot_link is not None:
            self.robot_link.close()


def robot_namespaces(namespace: str, scenario: Scenario) -> list[str]:
    """Each robot's namespace: the sim's for a scene's one robot, ``NS/NAME`` for each robot
    of a ``[[robots]]`` scene."""
    if not scenario.several:
        return [namespace]
    return [f"{namespace}/{entry.name}" for entry in scenario.robots]


def wait_alive(
    session: zenoh.Session,
    namespace: str,
    names: Sequence[str],
    timeout_s: float,
    give_up: Callable[[], bool],
) -> set[str]:
    """Wait until every service of ``names`` holds its token; a name ``ROBOT/SERVICE`` is
    that service in ``NS/ROBOT`` (a ``[[robots]]`` robot's). The missing ones, as named."""
    by_namespace: dict[str, list[str]] = {}
    for name in names:
        robot, _, service = name.rpartition("/")
        by_namespace.setdefault(f"{namespace}/{robot}" if robot else namespace, []).append(service)
    missing: set[str] = set()
    deadline = time.monotonic() + timeout_s
    for ns, services in by_namespace.items():
        liveliness = Liveliness(session, ns)
        gone = liveliness.wait_for(services, max(0.0, deadline - time.monotonic()), give_up)
        liveliness.close()
        prefix = ns[len(namespace) + 1 :]
        missing |= {f"{prefix}/{service}" if prefix else service for service in gone}
    return missing


def build(
    node: Node, params: SimParams, args: argparse.Namespace
) -> Callable[[threading.Event], None]:
    scenario = load_scenario(args.scenario)
    robot = load_robot()
    check_placement(scenario, robot)
    if scenario.several and params.ros2 != "off":
        raise ValueError(
            f"{args.scenario}: sim.ros2={params.ros2} is for a scene of one robot, not of "
            f"{len(scenario.robots)} ([[robots]])"
        )
    sim = Simulation(
        scenario, robot, params, depth=params.depth_camera, defer_render=params.render_worker
    )
    namespaces = robot_namespaces(node.namespace, scenario)
    nodes = [node] if not scenario.several else [node.sibling(ns) for ns in namespaces]
    link = Ros2Robot if params.ros2 != "off" else None
    robots = [RobotIO(n, sim, i, params, link) for i, n in enumerate(nodes)]

    def stalled(waiting: list[str], publishers: dict[str, str]) -> str:
        """Why lockstep stalled, naming the stage that holds the ticks up."""
        infos: dict[str, dict] = {}
        for ns in namespaces:
            infos |= query_infos(node.session, ns, INFO_TIMEOUT_S)
        stage, why = holdup(waiting, publishers, infos, params.lockstep_deadline_s)
        return (
            f"lockstep stalled: {MISSES_IN_A_ROW_LIMIT} deadlines of "
            f"{params.lockstep_deadline_s:g} s missed in a row; held up by "
            f"{stage or 'no stage'}: {why}"
        )

    def arrived_for(tick_ns: int) -> Callable[[], bool]:
        waits = [r.commands.arrived_for(tick_ns) for r in robots]
        return lambda: all(w() for w in waits)

    def loop(stop: threading.Event) -> None:
        node.announce()
        missing = wait_alive(
            node.session, node.namespace, args.await_services, params.await_timeout_s, stop.is_set
        )
        if missing and not stop.is_set():
            for r in robots:
                r.close()
            sim.close()
            raise RuntimeError(
                f"not alive after {params.await_timeout_s:.0f} s: {', '.join(sorted(missing))}"
            )
        # Who publishes what, while every stage still answers: a frozen one cannot later.
        publishers: dict[str, str] = {}
        if node.lockstep:
            for ns in namespaces:
                publishers |= publishers_of(query_infos(node.session, ns, INFO_TIMEOUT_S))
        log.info("clock starts (%s) with %s", node.clock_mode, scenario.name)
        ticks = sim.sample_all()
        next_wall = time.monotonic()
        misses_in_a_row = 0
        try:
            while not stop.is_set():
                for r, tick in zip(robots, ticks, strict=True):
                    r.publish(tick)
                if node.lockstep:
                    tick_ns = ticks[0].clock.ns
                    deadline = time.monotonic() + params.lockstep_deadline_s
                    if node.dispatch(deadline, arrived_for(tick_ns)):
                        misses_in_a_row = 0
                    else:
                        sim.record_deadline_miss()
                        misses_in_a_row += 1
                        if misses_in_a_row >= MISSES_IN_A_ROW_LIMIT and not stop.is_set():
                            waiting = [
                                k for r in robots for k in r.commands.missing(r.node, tick_ns)
                            ]
                            raise RuntimeError(stalled(waiting, publishers))
                else:
                    next_wall += params.control_period_s
                    node.dispatch(next_wall)
                    next_wall = max(next_wall, time.monotonic() - params.control_period_s)
                sim.advance()
                ticks = sim.sample_all()
                for r, tick in zip(robots, ticks, strict=True):
                    r.watch.check(sim, tick.truth, r.index)
        finally:
            for r in robots:
                r.close()
            sim.close()

    return loop


class CommandWatch:
    """Logs when the base's command goes stale (the base brakes to a stop), when the base then
    stands still (its true velocity under :data:`~sim_bridge.truth.STILL_MPS` and
    ``STILL_RADPS``) and when commands come again, at their sim times: the sim's own account
    of a stop, which a cut network cannot lose. With several robots each line names its
    robot's namespace (``whose``)."""

    def __init__(self, timeout_s: float, whose: str = "") -> None:
        self._timeout_s = timeout_s
        self._stale = True
        self._still = True
        self._whose = f"{whose}: " if whose else ""

    def check(self, sim: Simulation, truth: SimTruth, index: int = 0) -> None:
        stale, stamp_s = sim.cmd_vel_stale(index)
        v, omega = truth.velocity
        if stale and not self._still and abs(v) < STILL_MPS and abs(omega) < STILL_RADPS:
            self._still = True
            log.info("%sbase still at t=%.3f s", self._whose, sim.time_s)
        if stale == self._stale:
            return
        self._stale = stale
        self._still = stale and self._still
        if stale:
            log.warning(
                "%scmd_vel stale at t=%.3f s (the last counts from t=%.3f s; timeout %g s): "
                "the base stops",
                self._whose,
                sim.time_s,
                stamp_s,
                self._timeout_s,
            )
        else:
            log.info("%scmd_vel at t=%.3f s: the base follows it", self._whose, sim.time_s)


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
