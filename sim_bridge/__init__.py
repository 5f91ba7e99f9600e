"""The MuJoCo world of SPEC §4-§6: the robot, scenario files, sensors, truth and stepping.

Rendering is offscreen: unless the environment says otherwise, MuJoCo uses EGL (Mesa here), set
before anything imports ``mujoco``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
