"""The spiral-following law (thesis §2.7 eqs. 12-14, App. D) and the head law that keeps the
tag in view meanwhile (App. D ``head_controller``). Pure functions, no I/O.

Frames: robot frame x forward, y left; α is the angle of O_s in it and d its distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np

from common.params import NonNegative, OneOf, Positive, Range
from common.robot import Robot
from common.topics import MODE_IBVS

SIDES = ("fixed", "towards_target")
HEAD_DEPTHS = ("fixed", "tag_size")

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class SpiralParams:
    """See ``params.toml``."""

    alpha_star_deg: Annotated[float, Range(ge=-180, le=180)]
    d_star_m: Positive
    v_mps: Positive
    lambda_s: Positive
    lambda_head: NonNegative
    head_depth_m: Positive
    side: Annotated[str, OneOf(SIDES)]
    head_depth: Annotated[str, OneOf(HEAD_DEPTHS)]
    limit_omega: bool
    hold_stale_features: bool
    wrap_error: bool


@dataclass(frozen=True)
class SpiralLatch:
    """What the law latches when the mixer leaves IBVS mode (App. D
    ``init_alphaDistance_controller``): α* (rad), d* and d(0) (m), v (m/s), λ_s."""

    alpha_star: float
    d_star: float
    d0: float
    v: float
    lambda_s: float


def latch(params: SpiralParams, d0: float, target_side: float = 1.0) -> SpiralLatch:
    """The latch at distance ``d0`` from O_s; ``target_side`` (+1 left, -1 right) is used when
    ``side`` is ``towards_target``."""
    alpha_star = math.radians(params.alpha_star_deg)
    if params.side == "towards_target":
        alpha_star = math.copysign(abs(alpha_star), -target_side)
    return SpiralLatch(alpha_star, params.d_star_m, d0, params.v_mps, params.lambda_s)


def latched(inputs: SpiralInputs, params: SpiralParams) -> tuple[SpiralLatch | None, bool]:
    """The law to follow: latched afresh at every tick in IBVS mode (App. D), kept once the
    mixer has left it; and whether it was latched now outside IBVS mode, at the current
    distance as d(0): a spiral started mid-turn (restarted by its supervisor) would else
    command zero until the mixer next chose IBVS, and the mixer waits on it."""
    if not math.isfinite(inputs.d):
        return inputs.law, False
    if inputs.mode == MODE_IBVS:
        return latch(params, inputs.d, target_side(inputs)), False
    if inputs.law is None:
        return latch(params, inputs.d, target_side(inputs)), True
    return inputs.law, False


def normalised_distance_error(d: float, d_star: float, d0: float) -> float:
    """ε = sign(d* - d)·min(|d* - d| / |d* - d(0)|, 1) (eq. 14); ±1 when d(0) = d*."""
    gap = abs(d_star - d0)
    if gap < 1e-9:
        return math.copysign(1.0, d_star - d) if d != d_star else 0.0
    return math.copysign(min(abs(d_star - d) / gap, 1.0), d_star - d)


def alpha_d(alpha_star: float, d_star: float, d0: float) -> float:
    """α_d = sign(α*)·π - α* if d* > d(0), else α* (the seed's pair; the thesis prints the same
    condition twice)."""
    if d_star > d0:
        return math.copysign(math.pi, alpha_star) - alpha_star
    return alpha_star


def wrap_angle(angle: float) -> float:
    """The same angle in [-π, π) (rad)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def spiral_omega(d: float, alpha: float, law: SpiralLatch, wrap: bool = True) -> float:
    """ω = λ_s·E_s + (v/d)·sin α, E_s = α - α* - α_d·ε (eqs. 12-13, without the α_d·ε̇ term,
    as the seed); d > 0 (m). With ``wrap``, E_s is taken in [-π, π): the same turn on both sides
    of α = ±π (O_s behind), where the seed's unwrapped error jumps by 2π and turns the long
    way round."""
    if not d > 0:
        raise ValueError(f"d: expected > 0, got {d!r}")
    eps = normalised_distance_error(d, law.d_star, law.d0)
    error = alpha - law.alpha_star - alpha_d(law.alpha_star, law.d_star, law.d0) * eps
    if wrap:
        error = wrap_angle(error)
    return law.lambda_s * error + (law.v / d) * math.sin(alpha)


def head_omega(
    y0: float,
    theta_p: float,
    v: float,
    omega: float,
    lambda_head: float,
    delta_m: float,
    depth_m: float,
) -> float:
    """ω_p = -(λ_h·Y0 + L_y·J_b·q_b) / (L_y·J_h) (App. D): turn the head so the tag's mean column
    feature Y0 goes to 0 while the base moves with q_b = (v, ω). Camera on the pan axis
    (c_x = c_y = 0)."""
    l_y = np.array([-1.0 / depth_m, y0 / depth_m, 1.0 + y0 * y0])
    j_b = np.array(
        [
            [-math.sin(theta_p), delta_m * math.cos(theta_p)],
            [math.cos(theta_p), delta_m * math.sin(theta_p)],
            [0.0, -1.0],
        ]
    )
    j_h = np.array([0.0, 0.0, -1.0])
    return float(-(lambda_head * y0 + l_y @ j_b @ np.array([v, omega])) / (l_y @ j_h))


def mean_column(features: np.ndarray) -> float:
    """Y0: the mean of the 4 column features (odd entries of the 8)."""
    return float(np.mean(np.asarray(features, float)[1::2]))


@dataclass
class SpiralInputs:
    """The latest of each input: O_s (d, θ), Y0 (None without valid features), θ_p, mode."""

    d: float = math.nan
    theta: float = math.nan
    y0: float | None = None
    depth_m: float | None = None  # the tag's, from its size; None: the fixed head_depth_m
    head_pan: float = 0.0
    mode: int = MODE_IBVS
    law: SpiralLatch | None = None


def spiral_command(
    inputs: SpiralInputs, params: SpiralParams, robot: Robot
) -> tuple[float, float, float]:
    """(v, ω, ω_p); zero with no obstacle, as the seed. O_s is taken no nearer than the
    footprint's edge: laser processing never puts it inside, and a return there is a contact,
    where the law's v/d would grow without bound."""
    if not math.isfinite(inputs.d) or inputs.law is None:
        return 0.0, 0.0, 0.0
    d = max(inputs.d, robot.footprint_radius_m)
    omega = spiral_omega(d, inputs.theta, inputs.law, params.wrap_error)
    if params.limit_omega:
        omega = float(np.clip(omega, -robot.max_angular_radps, robot.max_angular_radps))
    omega_p = 0.0
    if inputs.y0 is not None:
        depth = inputs.depth_m if inputs.depth_m is not None else params.head_depth_m
        omega_p = head_omega(
            inputs.y0,
            inputs.head_pan,
            inputs.law.v,
            omega,
            params.lambda_head,
            robot.head_delta_m,
            depth,
        )
    return inputs.law.v, omega, omega_p


def target_side(inputs: SpiralInputs) -> float:
    """+1 when the tag is to the robot's left, -1 to its right (its bearing θ_p + atan(Y0))."""
    bearing = inputs.head_pan + (math.atan(inputs.y0) if inputs.y0 is not None else 0.0)
    return 1.0 if bearing >= 0 else -1.0
