"""The mixer's parameters: the posture law's gains must satisfy its stability conditions
(issue 18), in every profile."""

import math

import numpy as np
import pytest

from common import params
from common.params import ParamError
from services.mixer.approach import PostureGains, posture_command
from services.mixer.model import PARAMS_FILE, MixerParams


@pytest.mark.parametrize(
    ("overrides", "name"),
    [
        ({"pose_gain_rho": 0.0}, "pose_gain_rho"),  # k_ρ > 0
        ({"pose_gain_rho": -0.3}, "pose_gain_rho"),
        ({"pose_gain_beta": 0.0}, "pose_gain_beta"),  # k_β < 0
        ({"pose_gain_beta": 0.3}, "pose_gain_beta"),
        ({"pose_gain_alpha": 0.3}, "pose_gain_alpha"),  # k_α > k_ρ (here equal)
        ({"pose_gain_alpha": 0.2}, "pose_gain_alpha"),
    ],
)
def test_unstable_posture_gains_are_refused(overrides, name) -> None:
    with pytest.raises(ParamError, match=name):
        params.load(MixerParams, PARAMS_FILE, overrides)


@pytest.mark.parametrize("profile", ["default", "thesis"])
def test_the_shipped_gains_are_stable(profile: str) -> None:
    mixer = params.load(MixerParams, PARAMS_FILE, profile=profile)
    gains = mixer.posture_gains
    assert gains.rho > 0 and gains.beta < 0 and gains.alpha > gains.rho


def closed_loop_jacobian(gains: PostureGains) -> np.ndarray:
    """d(ρ̇, α̇, β̇)/d(ρ, α, β) at α = β = 0 of a unicycle under :func:`posture_command`: the
    goal (x, y, heading) in the robot frame moves as ẋ = -v + ω·y, ẏ = -ω·x, ḣ = -ω."""

    def rates(p: np.ndarray) -> np.ndarray:
        rho, alpha, beta = p
        x, y = rho * math.cos(alpha), rho * math.sin(alpha)
        v, omega = posture_command((x, y, alpha + beta), gains)
        dx, dy = -v + omega * y, -omega * x
        d_rho = (x * dx + y * dy) / rho
        d_alpha = (x * dy - y * dx) / rho**2
        return np.array([d_rho, d_alpha, -omega - d_alpha])

    at, h = np.array([1.0, 0.0, 0.0]), 1e-6
    return np.column_stack([(rates(at + h * e) - rates(at - h * e)) / (2 * h) for e in np.eye(3)])


def test_the_conditions_checked_are_the_laws_stability() -> None:
    """Random gains: the linearised closed loop is stable exactly when the gains' ranges and
    check() accept them
    (k_ρ > 0, k_β < 0, k_α > k_ρ: Siegwart & Nourbakhsh §3.6.2.4, with β = heading - α)."""
    rng = np.random.default_rng(3)
    base = params.load(MixerParams, PARAMS_FILE)
    for _ in range(300):
        rho, alpha, beta = rng.uniform(-1.5, 1.5, 3)
        eigen = np.linalg.eigvals(closed_loop_jacobian(PostureGains(rho, alpha, beta)))
        stable = bool(np.all(eigen.real < -1e-6))
        if min(abs(rho), abs(beta), abs(alpha - rho)) < 1e-2:
            continue  # on a boundary: marginal, to the finite differences' precision
        try:  # each gain's range, then check()'s k_α > k_ρ
            gains = params.replace(
                base, pose_gain_rho=rho, pose_gain_alpha=alpha, pose_gain_beta=beta
            )
            gains.check()
            accepted = True
        except ParamError:
            accepted = False
        assert accepted == stable, (rho, alpha, beta, eigen)
