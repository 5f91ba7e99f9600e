"""The MuJoCo world of the robot, its sensors and actuators (SPEC §4-§6); see README.md."""
