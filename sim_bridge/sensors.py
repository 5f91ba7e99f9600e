"""The robot's sensors (docs/design.md#simulation): laser by ray casting, head camera by offscreen
rendering, joint states from the model. Each turns the current ``MjData`` into a message."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from common.messages import Header, Image, JointState, LaserScan
from common.robot import Robot
from sim_bridge import realism, world
from sim_bridge import robot as robot_mjcf
from sim_bridge.params import SimParams


class Laser:
    """A planar scan from the laser site by ``mujoco.mj_multiRay``: only obstacle geoms are
    hit (the robot's, the floor's and the tag's groups are skipped). As in ROS (REP 117) a beam
    with no return within ``laser_range_max_m`` is ``+inf`` and one nearer than
    ``laser_range_min_m`` is ``-inf``. Realism (off by default): Gaussian noise on every
    return, dropped beams, and a mount turned by ``laser_yaw_error_deg`` (the beams cast from
    the turned laser, reported at their nominal angles). With several robots (``prefix``: the
    robot's in the model) it sees the other robots' footprints, not its own body's."""

    def __init__(
        self, model: mujoco.MjModel, robot: Robot, params: SimParams, prefix: str = ""
    ) -> None:
        self._model = model
        self._robot = robot
        self._site = model.site(prefix + robot_mjcf.LASER_SITE).id
        self._own_body = model.body(prefix + robot_mjcf.BASE_BODY).id
        angles = (
            robot.laser_angle_min_rad
            + robot.laser_angle_increment_rad * np.arange(robot.laser_beams)
            + math.radians(params.laser_yaw_error_deg)
        )
        self._local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        self._groups = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._groups[[world.OBSTACLE_GROUP, world.ROBOT_SHELL_GROUP]] = 1
        self._geom = np.zeros(robot.laser_beams, np.int32)
        self._dist = np.zeros(robot.laser_beams)
        self._noise_std = params.laser_noise_std_m
        self._dropout = params.laser_dropout
        self._seed = params.realism_seed

    def cast(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The exact distance (m; ``inf`` for no return within range) and geom id (-1 for none)
        of every beam, noise-free."""
        origin = data.site_xpos[self._site]
        rotation = data.site_xmat[self._site].reshape(3, 3)
        directions = self._local @ rotation.T
        mujoco.mj_multiRay(
            self._model,
            data,
            origin,
            directions.ravel(),
            self._groups,
            1,
            self._own_body,
            self._geom,
            self._dist,
            None,
            self._robot.laser_beams,
            self._robot.laser_range_max_m,
        )
        hit = self._geom >= 0
        return np.where(hit, self._dist, math.inf), np.where(hit, self._geom, -1)

    def ranges(self, data: mujoco.MjData, stamp_ns: int) -> np.ndarray:
        """The ranges (m) a scan stamped ``stamp_ns`` reports: noise added and beams dropped
        (drawn for that stamp), then the REP 117 infinities."""
        distances, _ = self.cast(data)
        if self._noise_std > 0 or self._dropout > 0:
            rng = realism.rng_at(self._seed, "laser", stamp_ns)
            if self._noise_std > 0:
                distances = distances + rng.normal(0.0, self._noise_std, distances.shape)
            distances = realism.drop_beams(distances, self._dropout, rng)
        r = self._robot
        distances = np.where(distances > r.laser_range_max_m, math.inf, distances)
        return np.where(distances < r.laser_range_min_m, -math.inf, distances)

    def scan(self, data: mujoco.MjData, stamp_ns: int) -> LaserScan:
        r = self._robot
        return LaserScan(
            header=Header.at(stamp_ns, robot_mjcf.LASER_SITE),
            angle_min=r.laser_angle_min_rad,
            angle_max=r.laser_angle_max_rad,
            angle_increment=r.laser_angle_increment_rad,
            time_increment=0.0,  # every beam at the same instant
            scan_time=1.0 / r.laser_rate_hz,
            range_min=r.laser_range_min_m,
            range_max=r.laser_range_max_m,
            ranges=self.ranges(data, stamp_ns).astype(np.float32),
        )


class Camera:
    """The head camera: ``mujoco.Renderer`` offscreen (``MUJOCO_GL=egl``), no shadows, no
    reflections, no multisampling; ``rgb8``, row 0 at the top. Realism (off by default):
    motion blur while the camera turns, then pixel noise drawn for the frame's stamp. The
    camera of the robot whose names start with ``prefix``; it sees the other robots'
    footprints (its own, around the camera, is culled). Call :meth:`close`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: Robot,
        params: SimParams | None = None,
        prefix: str = "",
    ) -> None:
        self._renderer = mujoco.Renderer(model, robot.camera_height_px, robot.camera_width_px)
        flags = self._renderer.scene.flags
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            flags[flag] = 0
        self._option = mujoco.MjvOption()
        self._option.geomgroup[world.ROBOT_SHELL_GROUP] = 1
        self._camera = model.camera(prefix + robot_mjcf.CAMERA).id
        self._f_px = robot.camera_f_px
        self._params = params
        # the camera's yaw rate: the base's (its free joint's angular z, in the level body's
        # frame) plus the pan's
        root = model.joint(prefix + robot_mjcf.ROOT_JOINT).dofadr[0]
        self._yaw_dofs = [root + 5, model.joint(prefix + robot.head_pan_joint).dofadr[0]]

    def pixels(self, data: mujoco.MjData, stamp_ns: int) -> np.ndarray:
        """The (H, W, 3) uint8 frame of the state ``data`` (the sample stamped ``stamp_ns``)."""
        self._renderer.update_scene(data, self._camera, self._option)
        pixels = self._renderer.render()
        p = self._params
        if p is None:
            return pixels
        if p.motion_blur_exposure_s > 0:
            yaw_rate = float(data.qvel[self._yaw_dofs].sum())
            pixels = realism.motion_blur(
                pixels, realism.blur_length_px(yaw_rate, p.motion_blur_exposure_s, self._f_px)
            )
        if p.image_noise_std > 0:
            pixels = realism.pixel_noise(
                pixels, p.image_noise_std, realism.rng_at(p.realism_seed, "image", stamp_ns)
            )
        return pixels

    def image(self, data: mujoco.MjData, stamp_ns: int) -> Image:
        frame = Header.at(stamp_ns, robot_mjcf.CAMERA_FRAME)
        return Image.from_array(frame, self.pixels(data, stamp_ns))

    def close(self) -> None:
        self._renderer.close()


class DepthCamera:
    """The head camera's registered depth (an RGB-D camera's, as the Xtion's
    ``depth_registered``): the same camera, pose and intrinsics, rendered in MuJoCo's depth mode
    as z-depth (m, along the optical axis, REP 118), ``32FC1``, NaN outside the sensor's range
    of use (``robot.toml``). It sees the obstacles and the floor, not the tag plate, which
    floats at camera height with no stand and which the laser skips too; and, with several
    robots, the others' footprints. Call :meth:`close`."""

    def __init__(self, model: mujoco.MjModel, robot: Robot, prefix: str = "") -> None:
        self._renderer = mujoco.Renderer(model, robot.camera_height_px, robot.camera_width_px)
        self._renderer.enable_depth_rendering()
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = 0
        groups = [world.OBSTACLE_GROUP, world.FLOOR_GROUP, world.ROBOT_SHELL_GROUP]
        self._option.geomgroup[groups] = 1
        self._camera = model.camera(prefix + robot_mjcf.CAMERA).id
        self._range = (robot.depth_range_min_m, robot.depth_range_max_m)

    def depth_m(self, data: mujoco.MjData) -> np.ndarray:
        """The (H, W) float32 z-depth (m) of the current state; NaN out of range."""
        self._renderer.update_scene(data, self._camera, self._option)
        depth = self._renderer.render()
        depth[(depth < self._range[0]) | (depth > self._range[1])] = np.nan
        return depth

    def image(self, data: mujoco.MjData, stamp_ns: int) -> Image:
        header = Header.at(stamp_ns, robot_mjcf.CAMERA_FRAME)
        return Image.from_array(header, self.depth_m(data), Image.DEPTH_ENCODING)

    def close(self) -> None:
        self._renderer.close()


class Joints:
    """Every joint of the robot by name: the head's pan and tilt, both wheels; position (rad),
    velocity (rad/s) and actuator effort (N·m). The wheels' as their encoders report them: with
    realism's ``wheel_slip``, (1 + slip) times what they rolled. Named as the robot names
    them, whatever ``prefix`` its joints have in the model."""

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: Robot,
        params: SimParams | None = None,
        prefix: str = "",
    ) -> None:
        self.names = [
            robot.head_pan_joint,
            robot.head_tilt_joint,
            robot.wheel_left_joint,
            robot.wheel_right_joint,
        ]
        joints = [model.joint(prefix + n) for n in self.names]
        self._qpos = np.array([j.qposadr[0] for j in joints])
        self._dof = np.array([j.dofadr[0] for j in joints])
        wheels = params.wheel_slip if params is not None else [0.0, 0.0]
        self._slip = np.array([0.0, 0.0, *wheels])  # in the order of names

    def state(self, data: mujoco.MjData, stamp_ns: int) -> JointState:
        position, velocity = data.qpos[self._qpos], data.qvel[self._dof]
        if np.any(self._slip):
            position = realism.encoder_angles(position, self._slip)
            velocity = realism.encoder_angles(velocity, self._slip)
        return JointState(
            header=Header.at(stamp_ns),
            name=list(self.names),
            position=position.tolist(),
            velocity=velocity.tolist(),
            effort=data.qfrc_actuator[self._dof].tolist(),
        )
