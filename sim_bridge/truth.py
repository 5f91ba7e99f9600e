"""Ground truth (docs/design.md#simulation), for reports and tests only: poses, measured
velocity, contacts and clearance, read from the MuJoCo state."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from common.messages import Header, SimTruth
from common.robot import Robot
from sim_bridge import robot as robot_mjcf
from sim_bridge import world
from sim_bridge.params import SimParams

STILL_MPS, STILL_RADPS = 0.02, 0.05  # the base stands still below these (|v|, |ω|)


class Truth:
    """Reads the truth of one model.

    Collision: any contact between a robot geom and a geom other than the floor (another
    robot's footprint too). Clearance: the distance (m) from the footprint body (the
    full-height cylinder) to the nearest obstacle surface or other robot's footprint, by
    ``mujoco.mj_geomDistance``; 0 while they touch, ``inf`` beyond ``clearance_max_m``. Of
    the robot whose names in the model start with ``prefix``."""

    def __init__(
        self, model: mujoco.MjModel, robot: Robot, params: SimParams, prefix: str = ""
    ) -> None:
        self._model = model
        base = model.body(prefix + robot_mjcf.BASE_BODY).id
        self._base = base
        root = model.joint(prefix + robot_mjcf.ROOT_JOINT)
        self._root_qvel = root.dofadr[0]
        self._pan_qpos = model.joint(prefix + robot.head_pan_joint).qposadr[0]
        self._camera = model.camera(prefix + robot_mjcf.CAMERA).id
        self._footprint = model.geom(prefix + robot_mjcf.FOOTPRINT_GEOM).id
        self._floor = model.geom(world.FLOOR_GEOM).id
        self._robot_geom = model.body_rootid[model.geom_bodyid] == base
        others = (model.geom_group == world.ROBOT_SHELL_GROUP) & ~self._robot_geom
        self._obstacles = np.flatnonzero((model.geom_group == world.OBSTACLE_GROUP) | others)
        self._distmax = params.clearance_max_m

    @property
    def obstacle_geoms(self) -> np.ndarray:
        """The ids of the geoms the laser and the clearance see (the other robots' too)."""
        return self._obstacles

    def pose(self, data: mujoco.MjData) -> tuple[float, float, float]:
        """The base's x, y (m) and yaw (rad)."""
        x, y, _ = data.xpos[self._base]
        xmat = data.xmat[self._base]
        return float(x), float(y), math.atan2(xmat[3], xmat[0])

    def velocity(self, data: mujoco.MjData) -> tuple[float, float]:
        """The base's measured forward speed (m/s) and yaw rate (rad/s)."""
        qvel = data.qvel[self._root_qvel : self._root_qvel + 6]
        xmat = data.xmat[self._base].reshape(3, 3)
        forward = xmat[:, 0]
        yaw_rate = (xmat @ qvel[3:6])[2]  # a free joint's angular velocity is in the body frame
        return float(qvel[0] * forward[0] + qvel[1] * forward[1]), float(yaw_rate)

    def camera(self, data: mujoco.MjData) -> tuple[float, float, float, float]:
        """The optical centre's x, y, z (m) and heading (rad): MuJoCo cameras look along -z."""
        x, y, z = data.cam_xpos[self._camera]
        look = -data.cam_xmat[self._camera].reshape(3, 3)[:, 2]
        return float(x), float(y), float(z), math.atan2(look[1], look[0])

    def contacts(self, data: mujoco.MjData) -> list[str]:
        """The names of the non-floor geoms touching the robot, sorted."""
        pairs = data.contact.geom[: data.ncon]
        robot = self._robot_geom[pairs]
        mixed = robot[:, 0] != robot[:, 1]
        others = np.where(robot[mixed, 0], pairs[mixed, 1], pairs[mixed, 0])
        others = np.unique(others[others != self._floor])
        return sorted(self._model.geom(int(g)).name for g in others)

    def clearance(self, data: mujoco.MjData) -> float:
        """Distance (m) from the footprint body to the nearest obstacle surface."""
        if self._obstacles.size == 0:
            return math.inf
        m = self._model
        centre = data.geom_xpos[self._footprint]
        reach = np.linalg.norm(data.geom_xpos[self._obstacles] - centre, axis=1)
        lower = reach - m.geom_rbound[self._obstacles] - m.geom_rbound[self._footprint]
        best = self._distmax
        for i in np.argsort(lower):
            if lower[i] >= best:
                break
            g = int(self._obstacles[i])
            best = min(best, mujoco.mj_geomDistance(m, data, self._footprint, g, best, None))
        return math.inf if best >= self._distmax else max(best, 0.0)

    def sample(self, data: mujoco.MjData, stamp_ns: int, deadline_misses: int) -> SimTruth:
        return SimTruth(
            header=Header.at(stamp_ns, "world"),
            pose=list(self.pose(data)),
            head_pan=float(data.qpos[self._pan_qpos]),
            camera=list(self.camera(data)),
            velocity=list(self.velocity(data)),
            contacts=self.contacts(data),
            clearance_m=self.clearance(data),
            deadline_misses=deadline_misses,
        )
