"""The laser processing service (thesis §3.1, App. B): the spiral centre O_s from each scan."""

from services.laser_processing.processing import (
    LaserParams,
    SpiralCenter,
    load_params,
    spiral_center,
)

__all__ = ["LaserParams", "SpiralCenter", "load_params", "spiral_center"]
