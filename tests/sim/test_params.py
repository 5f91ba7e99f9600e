"""The shipped parameter file holds exactly the dataclass's parameters, each once."""

import dataclasses
import tomllib

import pytest

from common.params import ParamError
from sim_bridge.params import PARAMS_FILE, SimParams, load_sim_params


def test_params_file_has_exactly_the_dataclass_fields() -> None:
    with PARAMS_FILE.open("rb") as f:
        keys = set(tomllib.load(f))
    assert keys == {f.name for f in dataclasses.fields(SimParams)}


def test_params_load_and_agree() -> None:
    p = load_sim_params()
    assert p.substeps * p.physics_timestep_s == pytest.approx(p.control_period_s)
    assert p.control_period_ns == round(p.control_period_s * 1e9)


def test_control_period_must_be_whole_physics_steps() -> None:
    with pytest.raises(ParamError, match="control_period_s"):
        load_sim_params({"control_period_s": 0.0105})
