"""The shipped parameter file: every default once, and the seed's values
(docs/design.md#profiles)."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from common.params import ParamError, replace
from common.robot import load_robot
from services.laser_processing.processing import PARAMS_FILE, LaserParams, load_params

from . import seed_port


def test_shipped_file_has_exactly_the_dataclass_fields():
    with PARAMS_FILE.open("rb") as f:
        raw = tomllib.load(f)
    raw.pop("profile", None)
    assert set(raw) == {f.name for f in dataclasses.fields(LaserParams)}
    assert isinstance(load_params(), LaserParams)


def test_defaults_are_the_seeds_values():
    p = load_params(profile="thesis")
    assert p.range_min_valid_m == seed_port.RANGE_MIN_VALID_M
    assert p.range_max_valid_m == seed_port.RANGE_MAX_VALID_M
    assert p.cluster_jump_m == seed_port.PC_THRESHOLD_M
    assert p.split_at_dropouts is True  # the seed splits after an inf return
    assert p.merge_distance_m == seed_port.MERGE_THRESHOLD_M
    assert p.barycentre_radius_m == 2 * 0.75  # 2·d*, d* the spiral's default
    assert p.barycentre == "local"
    assert load_robot().laser_x_m == seed_port.LASER_X_M


def test_thesis_profile_is_spec_3_1_exactly():
    """docs/design.md#laser-processing defines O_b as the local barycentre; the thesis
    profile is its laws and parameters exactly: the default profile differs only by its
    remedies, a merge distance wide enough to make one obstacle of a table's legs, a memory
    of O_s out of view, the depth fusion and the tops over legs."""
    remedies = {"merge_distance_m", "memory_s", "depth_fusion", "leg_tops"}
    with PARAMS_FILE.open("rb") as f:
        assert set(tomllib.load(f)["profile"]["thesis"]) == remedies
    thesis, default = load_params(profile="thesis"), load_params()
    assert replace(default, **{k: getattr(thesis, k) for k in remedies}) == thesis
    assert thesis.memory_s == 0
    assert not thesis.depth_fusion
    assert not thesis.leg_tops
    assert default.merge_distance_m > 1.5  # a 1.6 m table's legs are 1.5 m apart


@pytest.mark.parametrize(
    ("override", "name"),
    [
        ("barycentre=middle", "barycentre"),
        ("cluster_jump_m=0", "cluster_jump_m"),
        ("split_at_dropouts=1", "split_at_dropouts"),
        ("barycentre_radius_m=-1", "barycentre_radius_m"),
        ("merge_distance_m=-0.1", "merge_distance_m"),
        ("range_max_valid_m=0.1", "range_max_valid_m"),
        ("jump=0.2", "jump"),
    ],
)
def test_bad_values_are_refused_by_name(override, name):
    with pytest.raises(ParamError, match=name):
        load_params([override])
