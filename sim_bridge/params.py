"""The simulation's parameters (``params.toml``): each default defined there, once."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from common import params
from common.params import Finite, NonNegative, NonNegativeInt, Positive, PositiveInt
from common.ros2_wire import DISTRIBUTIONS as ROS2_DISTRIBUTIONS
from common.ros2_wire import MODES as ROS2_MODES
from common.ros2_wire import Layout

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class SimParams:
    """See ``params.toml``: time steps (s), laser noise (m), the base's and head's model."""

    physics_timestep_s: Positive
    control_period_s: Positive
    realism_seed: NonNegativeInt
    laser_noise_std_m: NonNegative
    laser_dropout: Annotated[float, params.Range(ge=0.0, lt=1.0)]
    laser_yaw_error_deg: Finite
    image_noise_std: NonNegative
    motion_blur_exposure_s: NonNegative
    camera_f_error: Annotated[float, params.Range(ge=-0.5, le=0.5)]
    tag_scale: Positive
    wheel_slip: list[Annotated[float, params.Range(ge=-0.5, le=0.5)]]
    command_delay_ticks: NonNegativeInt
    wheel_width_m: Positive
    wheel_mass_kg: Positive
    wheel_friction: Positive
    wheel_armature_kgm2: Positive
    wheel_timeconst_s: Positive
    wheel_kv: Positive
    wheel_max_torque_nm: Positive
    caster_radius_m: Positive
    caster_offset_m: Positive
    caster_timeconst_s: Positive
    base_clearance_m: NonNegative
    floor_margin_m: NonNegative
    head_mass_kg: Positive
    head_size_m: list[Positive]
    head_kp: Positive
    head_kv: NonNegative
    head_pan_kv: Positive
    tag_margin_cells: PositiveInt
    tag_cell_px: PositiveInt
    tag_thickness_m: Positive
    depth_camera: bool
    render_worker: bool
    render_slots: PositiveInt
    clearance_max_m: Positive
    lockstep_deadline_s: Positive
    image_latency_ticks: NonNegativeInt
    scan_latency_ticks: NonNegativeInt
    await_timeout_s: Positive
    ros2: Annotated[str, params.OneOf(("off", *ROS2_MODES))]
    ros2_distribution: Annotated[str, params.OneOf(ROS2_DISTRIBUTIONS)]
    ros2_domain_id: NonNegativeInt
    ros2_namespace: params.RosNamespace
    ros2_bridge_prefix: params.RosName

    @property
    def ros2_layout(self) -> Layout:
        """Where the sim, as a ROS 2 robot, puts its topics (``ros2`` not "off")."""
        return Layout(
            self.ros2,
            self.ros2_domain_id,
            self.ros2_namespace,
            self.ros2_bridge_prefix,
            self.ros2_distribution,
        )

    def check(self) -> None:
        if len(self.wheel_slip) != 2:
            raise params.ParamError("parameter 'wheel_slip': expected 2 values (left, right)")
        if len(self.head_size_m) != 3:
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
