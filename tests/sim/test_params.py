"""The shipped parameter file holds exactly the dataclass's parameters, each once."""

import dataclasses
import tomllib

import pytest

from common.params import ParamError
from sim_bridge.params import PARAMS_FILE, SimParams, load_sim_params


def test_params_file_has_exactly_the_dataclass_fields() -> None:
    with PARAMS_FILE.open("rb") as f:
        keys = set(tomllib.load(f)) - {"profile"}
    assert keys == {f.name for f in dataclasses.fields(SimParams)}


def test_the_default_profile_renders_depth_and_the_thesis_does_not() -> None:
    """The depth camera feeds the default profile's depth fusion; the thesis profile differs
    from the default in nothing else here, since its robot has a laser and an RGB camera only."""
    with PARAMS_FILE.open("rb") as f:
        assert set(tomllib.load(f)["profile"]["thesis"]) == {"depth_camera"}
    assert load_sim_params().depth_camera
    assert not load_sim_params(profile="thesis").depth_camera
    assert load_sim_params(["depth_camera=false"]).depth_camera is False


def test_params_load_and_agree() -> None:
    p = load_sim_params()
    assert p.substeps * p.physics_timestep_s == pytest.approx(p.control_period_s)
    assert p.control_period_ns == round(p.control_period_s * 1e9)


def test_control_period_must_be_whole_physics_steps() -> None:
    with pytest.raises(ParamError, match="control_period_s"):
        load_sim_params({"control_period_s": 0.0105})
