"""Actuation: base velocity commands to wheel speeds and head targets to the pan velocity,
within the robot's limits (docs/design.md#robot). Pure bookkeeping: no MuJoCo here."""

from __future__ import annotations

import math
from collections import deque

from common.robot import Robot

DUE_TOLERANCE_S = 1e-9  # sim times are sums of ticks: a command due at a tick is due there


def clamp(value: float, limit: float) -> float:
    """``value`` within [-limit, limit]."""
    return max(-limit, min(limit, value))


def rate_limit(current: float, target: float, max_step: float) -> float:
    """``current`` moved towards ``target`` by at most ``max_step``."""
    return current + clamp(target - current, max_step)


def _clamped(*values: tuple[str, float, float, str]) -> str | None:
    """``name asked -> got unit`` for each (name, asked, got, unit) that was clamped."""
    said = [f"{n} {asked:g} -> {got:g} {unit}" for n, asked, got, unit in values if asked != got]
    return ", ".join(said) or None


def wheel_speeds(v_mps: float, omega_radps: float, robot: Robot) -> tuple[float, float]:
    """Left and right wheel speeds (rad/s, positive rolls forward) of a base moving at
    ``v_mps`` forward and turning at ``omega_radps`` (left positive)."""
    half = robot.wheel_separation_m / 2
    r = robot.wheel_radius_m
    return (v_mps - omega_radps * half) / r, (v_mps + omega_radps * half) / r


class BaseDrive:
    """The base controller, as ros2_control's diff_drive_controller: the last ``cmd_vel``
    (v in m/s, ω in rad/s) clamped to |v| <= max_linear, |ω| <= max_angular; zero once it is
    older than ``cmd_vel_timeout_s`` of sim time (or before the first); the velocity actually
    commanded moves towards that target within the acceleration limits, one control tick at
    a time. With ``delay_s`` (realism) a command takes effect that much later than it came,
    as a real base's drive electronics and bus add."""

    def __init__(self, robot: Robot, delay_s: float = 0.0) -> None:
        self._robot = robot
        self._delay_s = delay_s
        self._pending: deque[tuple[float, tuple[float, float], float]] = deque()
        self._target = (0.0, 0.0)
        self._stamp_s = -math.inf
        self.v_mps = 0.0
        self.omega_radps = 0.0

    def command(self, v_mps: float, omega_radps: float, time_s: float) -> str | None:
        """A ``cmd_vel`` that arrived at sim time ``time_s`` (s); what was clamped (None if
        nothing was), for the log."""
        r = self._robot
        target = (clamp(v_mps, r.max_linear_mps), clamp(omega_radps, r.max_angular_radps))
        if self._delay_s > 0:
            self._pending.append((time_s + self._delay_s, target, time_s))
        else:
            self._target, self._stamp_s = target, time_s
        return _clamped(("v", v_mps, target[0], "m/s"), ("ω", omega_radps, target[1], "rad/s"))

    def _take_due(self, time_s: float) -> None:
        """The delayed commands due by ``time_s`` into effect, in the order they came."""
        while self._pending and self._pending[0][0] <= time_s + DUE_TOLERANCE_S:
            _, self._target, self._stamp_s = self._pending.popleft()

    @property
    def stamp_s(self) -> float:
        """The sim time the last command counts from (-inf before the first)."""
        return self._stamp_s

    def stale(self, time_s: float) -> bool:
        """Whether the last command is older than the timeout at ``time_s`` (or there is none)."""
        return time_s - self._stamp_s > self._robot.cmd_vel_timeout_s

    def target(self, time_s: float) -> tuple[float, float]:
        """The (v, ω) the base heads for at sim time ``time_s``: zero when the command is
        stale."""
        return (0.0, 0.0) if self.stale(time_s) else self._target

    def update(self, time_s: float, dt_s: float) -> tuple[float, float]:
        """Advance the commanded velocity by one tick of ``dt_s`` starting at ``time_s``;
        return the wheel speeds (rad/s) to drive."""
        self._take_due(time_s)
        v, omega = self.target(time_s)
        r = self._robot
        self.v_mps = rate_limit(self.v_mps, v, r.max_linear_accel_mps2 * dt_s)
        self.omega_radps = rate_limit(self.omega_radps, omega, r.max_angular_accel_radps2 * dt_s)
        return wheel_speeds(self.v_mps, self.omega_radps, r)


class HeadDrive:
    """The head's pan, as a joint trajectory controller: each command is a target angle (rad),
    clamped to the pan limit, to reach ``time_from_start`` (s) after it arrived; the pan moves
    towards it at (target - angle) / time left, at most ``head_max_pan_speed_radps``.

    So the seed's commands, "the measured angle plus ω_p/100 within 0.01 s" at 100 Hz, move
    the head at ω_p, as on the robot."""

    def __init__(self, robot: Robot, pan_rad: float) -> None:
        self._robot = robot
        self.target_rad = clamp(pan_rad, robot.head_pan_limit_rad)
        self._time_left_s = 0.0

    def command(self, pan_rad: float, time_from_start_s: float = 0.0) -> str | None:
        """What was clamped (None if nothing was), for the log."""
        self.target_rad = clamp(pan_rad, self._robot.head_pan_limit_rad)
        self._time_left_s = max(time_from_start_s, 0.0)
        return _clamped(("pan", pan_rad, self.target_rad, "rad"))

    def update(self, pan_rad: float, dt_s: float) -> float:
        """The pan velocity (rad/s) to drive for the next tick of ``dt_s``, the pan being at
        ``pan_rad``."""
        velocity = (self.target_rad - pan_rad) / max(self._time_left_s, dt_s)
        self._time_left_s = max(self._time_left_s - dt_s, 0.0)
        return clamp(velocity, self._robot.head_max_pan_speed_radps)
