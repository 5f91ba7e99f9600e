"""IBVS of base and head (thesis §2.6 eq. 8, App. E). Pure functions, no I/O.

Features (App. C): for each corner, ``row = (v - c_y)/f`` and ``col = -(u - c_x)/f``. The
camera's three controlled velocities, in the camera heading frame, are (lateral-left, forward,
-yaw rate) — the columns of the interaction matrix L — and the robot Jacobian J maps
q̇ = (v, ω, ω_p) to them, with the optical centre on the pan axis Δ ahead of the base centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np

from common.camera import depth_from_tag, tag_features_problem
from common.params import NonNegative, OneOf, ParamError, Positive

DEPTHS = ("fixed", "tag_size")
GAINS = ("constant", "adaptive")

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class IbvsParams:
    """See ``params.toml``."""

    lambda_v: Positive
    lambda_omega: Positive
    lambda_pan: Positive
    max_linear_mps: Positive
    max_angular_radps: Positive
    max_pan_radps: Positive
    depth: Annotated[str, OneOf(DEPTHS)]
    depth_m: Positive
    gain: Annotated[str, OneOf(GAINS)]
    lambda_zero: Positive
    lambda_slope: Positive
    damping: NonNegative

    def check(self) -> None:
        """ParamError unless an adaptive gain rises above the constant ones near zero."""
        if self.gain == "adaptive" and self.lambda_zero <= max(self.gains):
            raise ParamError(
                f"parameter 'lambda_zero': expected more than the gains at large errors "
                f"({max(self.gains):g}), got {self.lambda_zero:g}"
            )

    @property
    def gains(self) -> np.ndarray:
        return np.array([self.lambda_v, self.lambda_omega, self.lambda_pan])

    def gains_at(self, error: np.ndarray) -> np.ndarray:
        """Λ for the feature error ``error``: the constant gains, or each scaled by the
        adaptive gain's ratio λ(‖e‖∞)/λ∞ (:func:`adaptive_gain`, λ∞ = that component's gain),
        so that at large errors Λ is the constant one and near the goal it rises towards
        λ0 (the gains' ratios kept)."""
        if self.gain == "constant":
            return self.gains
        x = float(np.max(np.abs(error)))
        lam_inf = max(self.gains)
        scale = adaptive_gain(x, self.lambda_zero, lam_inf, self.lambda_slope) / lam_inf
        return self.gains * scale

    @property
    def limits(self) -> np.ndarray:
        return np.array([self.max_linear_mps, self.max_angular_radps, self.max_pan_radps])


def adaptive_gain(x: float, lambda_zero: float, lambda_inf: float, lambda_slope: float) -> float:
    """λ(x) = (λ0 − λ∞)·exp(−λ'0·x/(λ0 − λ∞)) + λ∞, as ViSP's ``vpAdaptiveGain``: λ0 at a
    zero error, falling with slope λ'0 to λ∞ at large errors (x, the error's ∞-norm). A
    constant gain slows as the error decays; this one keeps the last pixels quick while the
    far approach, saturated anyway, is unchanged."""
    span = lambda_zero - lambda_inf
    return span * math.exp(-lambda_slope * x / span) + lambda_inf


def damped_pinv(matrix: np.ndarray, damping: float) -> np.ndarray:
    """The pseudo-inverse, or with ``damping`` μ > 0 the damped least-squares inverse
    Σ σᵢ/(σᵢ² + μ²)·vᵢ·uᵢᵀ (Levenberg-Marquardt, Nakamura's singularity-robust inverse):
    directions far stronger than μ are inverted as before, those far weaker are not
    amplified. L·J has one such: the base turning one way and the head the other moves the
    camera only by Δ·ω sideways (σ ≈ 1e-4 with the tag 6 m away), and the plain inverse turns
    half a pixel of corner noise into ±0.23 rad/s of ω."""
    if damping == 0:
        return np.linalg.pinv(matrix)
    u, sigma, vt = np.linalg.svd(matrix, full_matrices=False)
    return vt.T @ np.diag(sigma / (sigma**2 + damping**2)) @ u.T


def interaction_matrix(s: np.ndarray, depth: np.ndarray | float) -> np.ndarray:
    """L (8×3) of App. E: rows ``[0, row/z, row·col]`` and ``[-1/z, col/z, 1 + col²]``."""
    s = np.asarray(s, float).reshape(4, 2)
    z = np.broadcast_to(np.asarray(depth, float), (4,))
    row, col = s[:, 0], s[:, 1]
    L = np.empty((8, 3))
    L[0::2] = np.stack([np.zeros(4), row / z, row * col], axis=1)
    L[1::2] = np.stack([-1.0 / z, col / z, 1.0 + col * col], axis=1)
    return L


def robot_jacobian(theta_p: float, delta_m: float) -> np.ndarray:
    """J (3×3) of App. E with the optical centre on the pan axis (c_x = c_y = 0)."""
    c, s = math.cos(theta_p), math.sin(theta_p)
    return np.array([[-s, delta_m * c, 0.0], [c, delta_m * s, 0.0], [0.0, -1.0, -1.0]])


def ibvs_command(
    s: np.ndarray,
    s_star: np.ndarray,
    theta_p: float,
    delta_m: float,
    params: IbvsParams,
    tag_size_m: float | None = None,
) -> np.ndarray:
    """q̇ = -Λ·(L·J)⁺·(s - s*) (eq. 8), Λ constant (the thesis) or adaptive
    (:meth:`IbvsParams.gains_at`), each component saturated (|v| ≤ 0.5, |ω| ≤ 0.25,
    |ω_p| ≤ 0.25 by default): (v, ω, ω_p). NaN, no command, for features that are no tag's
    image (:func:`common.camera.tag_features_problem`): L has no depth or no finite value."""
    if params.depth == "tag_size" and tag_size_m is None:
        raise ValueError("depth 'tag_size' needs tag_size_m")
    if tag_features_problem(s) is not None:
        return np.full(3, np.nan)
    depth = depth_from_tag(s, tag_size_m) if params.depth == "tag_size" else params.depth_m
    LJ = interaction_matrix(s, depth) @ robot_jacobian(theta_p, delta_m)
    error = np.asarray(s, float) - np.asarray(s_star, float)
    q_dot = -params.gains_at(error) * (damped_pinv(LJ, params.damping) @ error)
    return np.clip(q_dot, -params.limits, params.limits)
