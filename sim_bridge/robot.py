"""The robot's MJCF (docs/design.md#robot), built from ``common/robot.toml`` and ``params.toml``.

Kept apart from the scene as MuJoCo Menagerie keeps ``robot.xml`` apart from ``scene.xml``:
:func:`robot_xml` is a complete MJCF document that the scene includes (``world.py``).

Frames: the base body's origin lies on the floor under the midpoint of the wheel axis (the base
centre of the controllers), x forward, y left, z up. The wheels drive the base through friction
contacts with the floor; two frictionless spheres stand in for the passive casters. The head pans
about a vertical axis ``head_delta_m`` ahead of the base centre; the camera's optical centre lies
on that axis (and on the tilt axis), so panning turns the camera without moving it (App. E,
c_x = c_y = 0). Every robot geom is in :data:`ROBOT_GROUP`, which the laser's rays skip and the
renderer hides (the camera sits inside the head).
"""

from __future__ import annotations

from common.robot import Robot
from sim_bridge.params import SimParams

ROBOT_GROUP = 3
"""Geom group of every robot geom: hidden from the renderer (mjvOption's default shows 0-2) and
excluded from the laser's rays."""

FLOOR_BIT = 1
"""Collision bit of the floor: wheels and casters touch it, the footprint body does not. They
have it as their affinity only (contype 0), so no wheel touches another robot's: a wheel's
sphere reaches 0.30 m from the base centre at its axle, outside the 0.27 m footprint, and two
robots passing 0.05 m apart counted as a collision of their wheels (four_crossing 05)."""
BODY_BIT = 2
"""Collision bit of the footprint body and of the obstacles: an obstacle touches the footprint
body only, which encloses the robot (wheels and casters touch the floor only)."""

ROOT_JOINT = "root"
BASE_BODY = "base_footprint"
FOOTPRINT_GEOM = "base_footprint"
LASER_SITE = "base_laser_link"
CAMERA = "xtion_rgb"
CAMERA_FRAME = "xtion_rgb_optical_frame"
WHEEL_ACTUATOR_SUFFIX = "_velocity"
HEAD_ACTUATOR_SUFFIX = "_position"


def principal_offset_px(robot: Robot) -> tuple[float, float]:
    """MuJoCo's ``principalpixel`` for the robot's principal point (c_x, c_y).

    MuJoCo places the principal point at ((W - 1)/2 - p_x, (H - 1)/2 - p_y) in OpenCV's pixel
    convention (the centre of pixel (0, 0) at (0, 0); rows down), measured by rendering and
    checked by ``tests/sim/test_camera.py``."""
    return (
        (robot.camera_width_px - 1) / 2 - robot.camera_cx_px,
        (robot.camera_height_px - 1) / 2 - robot.camera_cy_px,
    )


def _n(*values: float) -> str:
    """Numbers as MJCF text, each written exactly (shortest round-trip form)."""
    return " ".join(repr(float(v)) for v in values)


def robot_xml(robot: Robot, params: SimParams) -> str:
    """The robot's MJCF document."""
    r, b = robot.wheel_radius_m, robot.wheel_separation_m
    body_height = robot.body_height_m - params.base_clearance_m
    pan_limit = robot.head_pan_limit_rad
    px, py = principal_offset_px(robot)
    f_px = robot.camera_f_px * (1.0 + params.camera_f_error)  # realism: calibrated ≠ real
    w, h = robot.camera_width_px, robot.camera_height_px
    hx, hy, hz = (s / 2 for s in params.head_size_m)
    torque = params.wheel_max_torque_nm
    stiff = _n(params.wheel_timeconst_s, 1.0)  # critically damped
    return f"""<mujoco model="tiago_like">
  <!-- Numbers from common/robot.toml (R) and sim_bridge/params.toml (P). -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="tiago">
      <geom group="{ROBOT_GROUP}" contype="0" conaffinity="0"/>
      <site group="{ROBOT_GROUP}"/>
      <default class="footprint">
        <!-- R footprint_radius_m, body_height_m; P base_clearance_m -->
        <geom type="cylinder" contype="{BODY_BIT}" conaffinity="{BODY_BIT}" rgba="0.75 0.75 0.8 1"/>
      </default>
      <default class="wheel">
        <!-- P wheel_armature_kgm2 -->
        <joint type="hinge" axis="0 1 0" armature="{_n(params.wheel_armature_kgm2)}"/>
        <!-- R wheel_radius_m; P wheel_width_m, wheel_mass_kg, wheel_friction. The wheel touches
             the floor as a sphere of its radius: one contact point under the wheel's centre
             (a cylinder's rim makes two, 4 cm apart, which scrub when the base turns). -->
        <geom type="sphere" size="{_n(r)}" mass="{_n(params.wheel_mass_kg)}"
              friction="{_n(params.wheel_friction)} 0.005 0.0001" solref="{stiff}"
              contype="0" conaffinity="{FLOOR_BIT}" rgba="0.1 0.1 0.1 1"/>
        <default class="wheel_visual">
          <geom type="cylinder" size="{_n(r, params.wheel_width_m / 2)}" zaxis="0 1 0" mass="0"
                contype="0" conaffinity="0"/>
        </default>
        <!-- P wheel_kv, wheel_max_torque_nm -->
        <velocity kv="{_n(params.wheel_kv)}" forcerange="{_n(-torque, torque)}"/>
      </default>
      <default class="caster">
        <!-- frictionless (condim 1, and priority so the floor's friction does not apply); P
             caster_timeconst_s: softer than the wheels, so the wheels carry the weight -->
        <geom type="sphere" size="{_n(params.caster_radius_m)}" condim="1" priority="1"
              solref="{_n(params.caster_timeconst_s, 1.0)}"
              contype="0" conaffinity="{FLOOR_BIT}" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="head">
        <joint type="hinge"/>
        <!-- P head_kp, head_kv: the tilt's position servo -->
        <position kp="{_n(params.head_kp)}" kv="{_n(params.head_kv)}"/>
        <!-- P head_pan_kv: the pan's velocity servo (a trajectory controller drives it) -->
        <velocity kv="{_n(params.head_pan_kv)}"/>
        <geom type="box" rgba="0.3 0.3 0.35 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="{BASE_BODY}" childclass="tiago">
      <freejoint name="{ROOT_JOINT}"/>
      <!-- R base_mass_kg: the whole base, a full-height body so a table top collides -->
      <geom name="{FOOTPRINT_GEOM}" class="footprint" mass="{_n(robot.base_mass_kg)}"
            size="{_n(robot.footprint_radius_m, body_height / 2)}"
            pos="0 0 {_n(params.base_clearance_m + body_height / 2)}"/>
      <!-- R laser_x_m, laser_z_m -->
      <site name="{LASER_SITE}" pos="{_n(robot.laser_x_m, 0, robot.laser_z_m)}" size="0.02"/>
      <!-- R wheel_separation_m: wheel centres at +-b/2, axis at height r -->
      <body name="wheel_left_link" pos="{_n(0, b / 2, r)}">
        <joint name="{robot.wheel_left_joint}" class="wheel"/>
        <geom name="wheel_left" class="wheel"/>
        <geom class="wheel_visual"/>
      </body>
      <body name="wheel_right_link" pos="{_n(0, -b / 2, r)}">
        <joint name="{robot.wheel_right_joint}" class="wheel"/>
        <geom name="wheel_right" class="wheel"/>
        <geom class="wheel_visual"/>
      </body>
      <!-- P caster_offset_m, caster_radius_m -->
      <geom name="caster_front" class="caster"
            pos="{_n(params.caster_offset_m, 0, params.caster_radius_m)}"/>
      <geom name="caster_back" class="caster"
            pos="{_n(-params.caster_offset_m, 0, params.caster_radius_m)}"/>
      <!-- R head_delta_m, camera_z_m, head_pan_limit_deg: the pan axis, vertical, through the
           camera's optical centre -->
      <body name="head_1_link" pos="{_n(robot.head_delta_m, 0, robot.camera_z_m)}">
        <joint name="{robot.head_pan_joint}" class="head" axis="0 0 1"
               range="{_n(-pan_limit, pan_limit)}"/>
        <!-- P head_size_m, head_mass_kg -->
        <geom name="head" class="head" size="{_n(hx, hy, hz)}" mass="{_n(params.head_mass_kg)}"/>
        <body name="head_2_link">
          <joint name="{robot.head_tilt_joint}" class="head" axis="0 1 0"/>
          <geom name="xtion" class="head" size="{_n(hx / 2, hy / 2, hz / 2)}"/>
          <!-- R camera_width_px, camera_height_px, camera_f_px (times 1 + P camera_f_error),
               camera_cx_px, camera_cy_px:
               level, looking along the head's x; sensorsize in pixels, so one length unit
               is one pixel; principalpixel from principal_offset_px() -->
          <camera name="{CAMERA}" xyaxes="0 -1 0 0 0 1" resolution="{w} {h}"
                  sensorsize="{w} {h}" focalpixel="{_n(f_px, f_px)}"
                  principalpixel="{_n(px, py)}"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="{robot.wheel_left_joint}{WHEEL_ACTUATOR_SUFFIX}" class="wheel"
              joint="{robot.wheel_left_joint}"/>
    <velocity name="{robot.wheel_right_joint}{WHEEL_ACTUATOR_SUFFIX}" class="wheel"
              joint="{robot.wheel_right_joint}"/>
    <velocity name="{robot.head_pan_joint}{HEAD_ACTUATOR_SUFFIX}" class="head"
              joint="{robot.head_pan_joint}"
              ctrlrange="{_n(-robot.head_max_pan_speed_radps, robot.head_max_pan_speed_radps)}"/>
    <!-- the tilt is held at 0 -->
    <position name="{robot.head_tilt_joint}{HEAD_ACTUATOR_SUFFIX}" class="head"
              joint="{robot.head_tilt_joint}"/>
  </actuator>
</mujoco>
"""
