"""The MuJoCo world: the robot, scenario files, sensors, truth and stepping
(docs/design.md#simulation, docs/scenarios.md).

Rendering is offscreen: unless the environment says otherwise, MuJoCo uses EGL (Mesa here), set
before anything imports ``mujoco``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
