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
from sim_bridge.actuation import BaseDrive, HeadDrive
from sim_bridge.params import SimParams
from sim_bridge.render import Frame
from sim_bridge.scenario import Scenario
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


class Simulation:
    """A scenario's world with the robot at its start pose.

    ``camera=False`` skips the renderer (no images), for physics-only uses; ``depth=True`` also
    renders the head camera's depth at each scan; ``defer_render=True`` renders neither but
    says in each tick's ``frame`` what is due, for a :class:`~sim_bridge.render.RenderWorker`.
    Call :meth:`close` (or use it as a context manager) to free the renderers."""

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
        self._base = BaseDrive(robot, params.command_delay_ticks * params.control_period_s)
        self._head = HeadDrive(robot, scenario.robot.head_rad)
        self._laser = Laser(self.model, robot, params)
        self._images = camera
        self._depths = depth
        self._defer = defer_render
        self._camera = Camera(self.model, robot, params) if camera and not defer_render else None
        self._depth = DepthCamera(self.model, robot) if depth and not defer_render else None
        self._joints = Joints(self.model, robot, params)
        self._truth = Truth(self.model, robot, params)
        self._scan_schedule = _Schedule(robot.laser_rate_hz)
        self._image_schedule = _Schedule(robot.camera_rate_hz)
        m = self.model
        self._wheels = [
            m.actuator(robot.wheel_left_joint + robot_mjcf.WHEEL_ACTUATOR_SUFFIX).id,
            m.actuator(robot.wheel_right_joint + robot_mjcf.WHEEL_ACTUATOR_SUFFIX).id,
        ]
        self._pan = m.actuator(robot.head_pan_joint + robot_mjcf.HEAD_ACTUATOR_SUFFIX).id
        self._place_robot()

    def _place_robot(self) -> None:
        """The initial state: the base at the scenario's start pose, the head at its pan."""
        start = self.scenario.robot
        x, y, _ = start.pose
        yaw = start.yaw_rad
        root = self.data.joint(robot_mjcf.ROOT_JOINT)
        root.qpos[:] = (x, y, 0.0, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self.data.joint(self.robot.head_pan_joint).qpos[0] = self._head.target_rad
        mujoco.mj_forward(self.model, self.data)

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
        self, v_mps: float, omega_radps: float, stamp_s: float | None = None
    ) -> str | None:
        """The base's velocity command, clamped to the base's limits; what was clamped, if
        anything. Its age counts towards the timeout from ``stamp_s`` (the sim time it was
        computed at: a command that waited in a queue is that much older) or, without one,
        from now."""
        since_s = self.time_s if stamp_s is None else min(stamp_s, self.time_s)
        return self._base.command(v_mps, omega_radps, since_s)

    def cmd_vel_stale(self) -> tuple[bool, float]:
        """Whether the base's command is stale now (the base brakes to a stop), and the sim
        time its last command counts from (-inf before the first)."""
        return self._base.stale(self.time_s), self._base.stamp_s

    def set_head_target(self, pan_rad: float, time_from_start_s: float = 0.0) -> str | None:
        """The head's pan target (rad), clamped to the pan limit, to reach
        ``time_from_start_s`` from now (at once if 0: at the speed limit); what was clamped."""
        return self._head.command(pan_rad, time_from_start_s)

    def record_deadline_miss(self) -> None:
        """Count a lockstep tick that went on without the mixer's command
        (docs/design.md#lockstep)."""
        self.deadline_misses += 1

    # --- stepping ---------------------------------------------------------------------------

    def step(self) -> Tick:
        """Advance one control tick and return the messages due at the new time."""
        self.advance()
        return self.sample()

    def advance(self) -> None:
        """Advance one control tick (commands applied, physics stepped), sampling nothing."""
        dt = self.params.control_period_s
        self.data.ctrl[self._wheels] = self._base.update(self.time_s, dt)
        pan = self.data.joint(self.robot.head_pan_joint).qpos[0]
        self.data.ctrl[self._pan] = self._head.update(float(pan), dt)
        for _ in range(self.params.substeps):
            mujoco.mj_step(self.model, self.data)
        self._tick += 1

    def sample(self) -> Tick:
        """The messages due at the current tick (at tick 0: every sensor)."""
        now = self.time_ns
        scan = self.cast_scan() if self._scan_schedule.due(now) else None
        image_due = self._images and self._image_schedule.due(now)
        depth_due = self._depths and scan is not None
        clock = Clock(
            Time.from_ns(now),
            self._tick,
            self._period_ns,
            scan is not None,
            image_due,
            depth_due,
            self.params.image_latency_ticks,
            self.params.scan_latency_ticks,
        )
        if self._defer:
            frame = Frame(now, image_due, depth_due) if image_due or depth_due else None
            return Tick(clock, self.joint_states(), scan, None, self.truth(), None, frame)
        image = self.render_image() if image_due else None
        depth = self.render_depth() if depth_due else None
        return Tick(clock, self.joint_states(), scan, image, self.truth(), depth)

    # --- sensors, usable alone --------------------------------------------------------------

    def cast_scan(self) -> LaserScan:
        """A laser scan of the current state."""
        return self._laser.scan(self.data, self.time_ns)

    def laser_hits(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free distance (m, ``inf`` for none) and geom id of every beam now."""
        return self._laser.cast(self.data)

    def render_image(self) -> Image:
        """The head camera's frame of the current state."""
        if self._camera is None:
            raise RuntimeError("this Simulation renders no image in line (camera or defer_render)")
        return self._camera.image(self.data, self.time_ns)

    def render_depth(self) -> Image:
        """The head camera's depth (``32FC1``, m) of the current state."""
        if self._depth is None:
            raise RuntimeError("this Simulation renders no depth in line (depth or defer_render)")
        return self._depth.image(self.data, self.time_ns)

    def joint_states(self) -> JointState:
        return self._joints.state(self.data, self.time_ns)

    def truth(self) -> SimTruth:
        return self._truth.sample(self.data, self.time_ns, self.deadline_misses)

    @property
    def obstacle_geoms(self) -> list[str]:
        """The names of the geoms the laser sees and the clearance measures."""
        return [self.model.geom(int(g)).name for g in self._truth.obstacle_geoms]

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warnings raised so far, by name, with their counts."""
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(mujoco.mjtWarning.mjNWARNING)
            if self.data.warning[i].number
        }

    # --- life -------------------------------------------------------------------------------

    def close(self) -> None:
        """Free the renderer."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        if self._depth is not None:
            self._depth.close()
            self._depth = None

    def __enter__(self) -> Simulation:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
