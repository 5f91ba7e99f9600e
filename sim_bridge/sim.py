"""The simulation's stepping API (docs/design.md#simulation), independent of any transport.

One :meth:`Simulation.step` is one control tick (``control_period_s``): the latest commands are
applied, physics advances by ``control_period_s / physics_timestep_s`` MuJoCo steps, and the
messages due at the new time are returned. Tick ``n`` is at sim time ``n * control_period_s``;
every stamp is that time in ns. A sensor of rate R is sampled at the first tick whose time
reaches its k-th due time k/R (k = 0, 1, ...), so its average rate is exactly R.
:meth:`Simulation.sample` gives tick 0's messages before the first step.

The same inputs give bit-identical outputs: MuJoCo is deterministic, the laser noise is seeded,
and sim time never follows message arrival.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import TracebackType

import mujoco
import numpy as np

from common.messages import NS_PER_S, Clock, Image, JointState, LaserScan, SimTruth, Time
from common.robot import Robot
from sim_bridge import robot as robot_mjcf
from sim_bridge import world
from sim_bridge.actuation import BaseDrive, HeadDrive
from sim_bridge.params import SimParams
from sim_bridge.render import Frame
from sim_bridge.scenario import RobotEntry, Scenario
from sim_bridge.sensors import Camera, DepthCamera, Joints, Laser
from sim_bridge.truth import Truth
from sim_bridge.world import build_model


@dataclass(frozen=True)
class Tick:
    """The messages of one control tick; ``scan``, ``image`` and ``depth`` are None when not
    due (the depth is rendered at the scan's ticks, when the sim renders it at all), and
    ``image`` and ``depth`` also when the render is deferred: ``frame`` then says what to
    render of the current state (:mod:`sim_bridge.render`)."""

    clock: Clock
    joint_states: JointState
    scan: LaserScan | None
    image: Image | None
    truth: SimTruth
    depth: Image | None = None
    frame: Frame | None = None


class _Schedule:
    """The ticks at which a sensor of ``rate_hz`` is sampled: due times k/rate, k = 0, 1, ..."""

    def __init__(self, rate_hz: float) -> None:
        self._rate_hz = rate_hz
        self._count = 0

    def due(self, time_ns: int) -> bool:
        """Whether a sample is due at ``time_ns``; if so, it counts as taken."""
        if self._count * NS_PER_S > time_ns * self._rate_hz:
            return False
        while self._count * NS_PER_S <= time_ns * self._rate_hz:
            self._count += 1
        return True


class _Body:
    """One robot in the world: its drives, sensors and actuators (names ``prefix``-ed)."""

    def __init__(
        self,
        sim: Simulation,
        entry: RobotEntry,
        *,
        camera: bool,
        depth: bool,
    ) -> None:
        m, robot, params = sim.model, sim.robot, sim.params
        self.entry = entry
        self.prefix = world.robot_prefix(entry.name)
        self.base = BaseDrive(robot, params.command_delay_ticks * params.control_period_s)
        self.head = HeadDrive(robot, entry.start.head_rad)
        self.laser = Laser(m, robot, params, self.prefix)
        self.camera = Camera(m, robot, params, self.prefix) if camera else None
        self.depth = DepthCamera(m, robot, self.prefix) if depth else None
        self.joints = Joints(m, robot, params, self.prefix)
        self.truth = Truth(m, robot, params, self.prefix)
        self.wheels = [
            m.actuator(self.prefix + robot.wheel_left_joint + robot_mjcf.WHEEL_ACTUATOR_SUFFIX).id,
            m.actuator(self.prefix + robot.wheel_right_joint + robot_mjcf.WHEEL_ACTUATOR_SUFFIX).id,
        ]
        self.pan_joint = self.prefix + robot.head_pan_joint
        self.pan = m.actuator(self.pan_joint + robot_mjcf.HEAD_ACTUATOR_SUFFIX).id

    def place(self, data: mujoco.MjData) -> None:
        """The base at the start pose, the head at its pan."""
        start = self.entry.start
        x, y, _ = start.pose
        yaw = start.yaw_rad
        root = data.joint(self.prefix + robot_mjcf.ROOT_JOINT)
        root.qpos[:] = (x, y, 0.0, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        data.joint(self.pan_joint).qpos[0] = self.head.target_rad

    def actuate(self, data: mujoco.MjData, time_s: float, dt: float) -> None:
        """The drives' controls for the next step."""
        data.ctrl[self.wheels] = self.base.update(time_s, dt)
        data.ctrl[self.pan] = self.head.update(float(data.joint(self.pan_joint).qpos[0]), dt)

    def close(self) -> None:
        for renderer in (self.camera, self.depth):
            if renderer is not None:
                renderer.close()
        self.camera = self.depth = None


class Simulation:
    """A scenario's world with each robot at its start pose.

    ``camera=False`` skips the renderer (no images), for physics-only uses; ``depth=True`` also
    renders the head camera's depth at each scan; ``defer_render=True`` renders neither but
    says in each tick's ``frame`` what is due, for a :class:`~sim_bridge.render.RenderWorker`.
    A scene of several robots (``[[robots]]``) steps them in one world: the methods that take
    ``index`` act on that robot (0, the first, by default), and :meth:`sample_all` gives each
    robot's messages of a tick. Call :meth:`close` (or use it as a context manager) to free
    the renderers."""

    def __init__(
        self,
        scenario: Scenario,
        robot: Robot,
        params: SimParams,
        *,
        camera: bool = True,
        depth: bool = False,
        defer_render: bool = False,
    ) -> None:
        self.scenario = scenario
        self.robot = robot
        self.params = params
        self.model = build_model(scenario, robot, params)
        self.data = mujoco.MjData(self.model)
        self._tick = 0
        self._period_ns = params.control_period_ns
        self.deadline_misses = 0
        self._images = camera
        self._depths = depth
        self._defer = defer_render
        self._bodies = [
            _Body(
                self,
                entry,
                camera=camera and not defer_render,
                depth=depth and not defer_render,
            )
            for entry in scenario.robots
        ]
        self._scan_schedule = _Schedule(robot.laser_rate_hz)
        self._image_schedule = _Schedule(robot.camera_rate_hz)
        for body in self._bodies:
            body.place(self.data)
        mujoco.mj_forward(self.model, self.data)

    @property
    def prefixes(self) -> list[str]:
        """Each robot's prefix of its names in the model, in the scenario's order."""
        return [body.prefix for body in self._bodies]

    # --- time -------------------------------------------------------------------------------

    @property
    def tick(self) -> int:
        """The index of the current tick (0 before the first step)."""
        return self._tick

    @property
    def time_ns(self) -> int:
        return self._tick * self._period_ns

    @property
    def time_s(self) -> float:
        return self.time_ns / NS_PER_S

    # --- commands ---------------------------------------------------------------------------

    def set_cmd_vel(
        self, v_mps: float, omega_radps: float, stamp_s: float | None = None, index: int = 0
    ) -> str | None:
        """The base's velocity command, clamped to the base's limits; what was clamped, if
        anything. Its age counts towards the timeout from ``stamp_s`` (the sim time it was
        computed at: a command that waited in a queue is that much older) or, without one,
        from now."""
        since_s = self.time_s if stamp_s is None else min(stamp_s, self.time_s)
        return self._bodies[index].base.command(v_mps, omega_radps, since_s)

    def cmd_vel_stale(self, index: int = 0) -> tuple[bool, float]:
        """Whether the base's command is stale now (the base brakes to a stop), and the sim
        time its last command counts from (-inf before the first)."""
        base = self._bodies[index].base
        return base.stale(self.time_s), base.stamp_s

    def set_head_target(
        self, pan_rad: float, time_from_start_s: float = 0.0, index: int = 0
    ) -> str | None:
        """The head's pan target (rad), clamped to the pan limit, to reach
        ``time_from_start_s`` from now (at once if 0: at the speed limit); what was clamped."""
        return self._bodies[index].head.command(pan_rad, time_from_start_s)

    def record_deadline_miss(self) -> None:
        """Count a lockstep tick that went on without the mixer's command
        (docs/design.md#lockstep)."""
        self.deadline_misses += 1

    # --- stepping ---------------------------------------------------------------------------

    def step(self) -> Tick:
        """Advance one control tick and return the (first robot's) messages due at the new
        time."""
        self.advance()
        return self.sample()

    def advance(self) -> None:
        """Advance one control tick (commands applied, physics stepped), sampling nothing."""
        dt = self.params.control_period_s
        for body in self._bodies:
            body.actuate(self.data, self.time_s, dt)
        for _ in range(self.params.substeps):
            mujoco.mj_step(self.model, self.data)
        self._tick += 1

    def sample(self) -> Tick:
        """The messages due at the current tick (at tick 0: every sensor), of the first robot
        (of a scene's one robot)."""
        return self.sample_all()[0]

    def sample_all(self) -> list[Tick]:
        """Each robot's messages due at the current tick, in the scenario's order: one clock,
        each robot's sensors."""
        now = self.time_ns
        scan_due = self._scan_schedule.due(now)
        image_due = self._images and self._image_schedule.due(now)
        depth_due = self._depths and scan_due
        clock = Clock(
            Time.from_ns(now),
            self._tick,
            self._period_ns,
            scan_due,
            image_due,
            depth_due,
            self.params.image_latency_ticks,
            self.params.scan_latency_ticks,
        )
        ticks = []
        for i in range(len(self._bodies)):
            scan = self.cast_scan(i) if scan_due else None
            if self._defer:
                frame = Frame(now, image_due, depth_due) if image_due or depth_due else None
                ticks.append(
                    Tick(clock, self.joint_states(i), scan, None, self.truth(i), None, frame)
                )
                continue
            image = self.render_image(i) if image_due else None
            depth = self.render_depth(i) if depth_due else None
            ticks.append(Tick(clock, self.joint_states(i), scan, image, self.truth(i), depth))
        return ticks

    # --- sensors, usable alone --------------------------------------------------------------

    def cast_scan(self, index: int = 0) -> LaserScan:
        """A laser scan of the current state."""
        return self._bodies[index].laser.scan(self.data, self.time_ns)

    def laser_hits(self, index: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free distance (m, ``inf`` for none) and geom id of every beam now."""
        return self._bodies[index].laser.cast(self.data)

    def render_image(self, index: int = 0) -> Image:
        """The head camera's frame of the current state."""
        camera = self._bodies[index].camera
        if camera is None:
            raise RuntimeError("this Simulation renders no image in line (camera or defer_render)")
        return camera.image(self.data, self.time_ns)

    def render_depth(self, index: int = 0) -> Image:
        """The head camera's depth (``32FC1``, m) of the current state."""
        depth = self._bodies[index].depth
        if depth is None:
            raise RuntimeError("this Simulation renders no depth in line (depth or defer_render)")
        return depth.image(self.data, self.time_ns)

    def joint_states(self, index: int = 0) -> JointState:
        return self._bodies[index].joints.state(self.data, self.time_ns)

    def truth(self, index: int = 0) -> SimTruth:
        return self._bodies[index].truth.sample(self.data, self.time_ns, self.deadline_misses)

    @property
    def obstacle_geoms(self) -> list[str]:
        """The names of the geoms the (first robot's) laser sees and the clearance measures."""
        return [self.model.geom(int(g)).name for g in self._bodies[0].truth.obstacle_geoms]

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warnings raised so far, by name, with their counts."""
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(mujoco.mjtWarning.mjNWARNING)
            if self.data.warning[i].number
        }

    # --- life -------------------------------------------------------------------------------

    def close(self) -> None:
        """Free the renderers."""
        for body in self._bodies:
            body.close()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
