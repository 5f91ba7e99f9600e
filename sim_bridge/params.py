"""The simulation's parameters (``params.toml``): each default defined there, once."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common import params

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class SimParams:
    """See ``params.toml``: time steps (s), laser noise (m), the base's and head's model."""

    physics_timestep_s: float
    control_period_s: float
    laser_noise_std_m: float
    laser_noise_seed: int
    wheel_width_m: float
    wheel_mass_kg: float
    wheel_friction: float
    wheel_armature_kgm2: float
    wheel_timeconst_s: float
    wheel_kv: float
    wheel_max_torque_nm: float
    caster_radius_m: float
    caster_offset_m: float
    caster_timeconst_s: float
    base_clearance_m: float
    head_mass_kg: float
    head_size_m: list[float]
    head_kp: float
    head_kv: float
    head_pan_kv: float
    tag_margin_cells: int
    tag_cell_px: int
    tag_thickness_m: float
    depth_camera: bool
    clearance_max_m: float
    lockstep_deadline_s: float
    await_timeout_s: float

    def check(self) -> None:
        params.positive(
            self,
            "physics_timestep_s",
            "control_period_s",
            "wheel_width_m",
            "wheel_mass_kg",
            "wheel_friction",
            "wheel_kv",
            "wheel_max_torque_nm",
            "caster_radius_m",
            "caster_offset_m",
            "wheel_armature_kgm2",
            "wheel_timeconst_s",
            "caster_timeconst_s",
            "head_mass_kg",
            "head_kp",
            "head_pan_kv",
            "tag_margin_cells",
            "tag_cell_px",
            "tag_thickness_m",
            "clearance_max_m",
            "lockstep_deadline_s",
            "await_timeout_s",
        )
        if self.laser_noise_std_m < 0 or self.head_kv < 0 or self.base_clearance_m < 0:
            raise params.ParamError(
                "parameters 'laser_noise_std_m', 'head_kv', 'base_clearance_m': expected >= 0"
            )
        if len(self.head_size_m) != 3 or min(self.head_size_m) <= 0:
            raise params.ParamError("parameter 'head_size_m': expected 3 sizes > 0")
        ratio = self.control_period_s / self.physics_timestep_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise params.ParamError(
                "parameter 'control_period_s': expected a whole number of physics_timestep_s"
            )

    @property
    def substeps(self) -> int:
        """Physics steps in one control tick."""
        return round(self.control_period_s / self.physics_timestep_s)

    @property
    def control_period_ns(self) -> int:
        return round(self.control_period_s * 1e9)


def load_sim_params(
    overrides: Iterable[str] | Mapping[str, Any] = (), profile: str = "default"
) -> SimParams:
    return params.load(SimParams, PARAMS_FILE, overrides, profile)
