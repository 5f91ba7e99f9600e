"""The mixer's shape (docs/design.md#mixer-behaviours): the profiles select the behaviours
that compose.py puts round the thesis' state machine; the thesis profile selects none."""

import math

import pytest

from common import params
from common.robot import load_robot
from services.mixer.compose import BEHAVIOURS, active_behaviours
from services.mixer.model import PARAMS_FILE, MixerParams

ROBOT = load_robot()
THESIS_VALUES = params.read_toml(PARAMS_FILE)["profile"]["thesis"]
NAMES = [b.name for b in BEHAVIOURS]
CANDIDATES = {"take_the_gap": {"take_the_gap": True}}  # off in both profiles for now
TOGETHER = ("leave_aligned_deg", "leave_near_m")  # either leaves for the goal: one behaviour
GROUPS = [TOGETHER] + [(name,) for name in sorted(THESIS_VALUES) if name not in TOGETHER]


def test_the_thesis_profile_selects_no_behaviour_and_the_default_every_one_but_candidates() -> None:
    thesis = params.load(MixerParams, PARAMS_FILE, profile="thesis")
    default = params.load(MixerParams, PARAMS_FILE)
    assert active_behaviours(thesis, ROBOT) == ()
    assert active_behaviours(default, ROBOT) == tuple(n for n in NAMES if n not in CANDIDATES)
    for name, on in CANDIDATES.items():
        assert name in active_behaviours(params.load(MixerParams, PARAMS_FILE, on), ROBOT)
    assert len(set(NAMES)) == len(NAMES)
    # without the robot's geometry only the behaviours that need none run
    assert active_behaviours(default, None) == tuple(
        b.name for b in BEHAVIOURS if not b.needs_robot
    )


@pytest.mark.parametrize("names", GROUPS)
def test_each_thesis_value_alone_deselects_behaviours(names: tuple[str, ...]) -> None:
    """Each parameter the thesis profile sets (the two of ``leave_towards_goal`` together), set
    alone on the default profile, turns off at least one behaviour: the profile's table and the
    behaviours' selectors say the same thing."""
    one = params.load(MixerParams, PARAMS_FILE, {name: THESIS_VALUES[name] for name in names})
    assert set(active_behaviours(one, ROBOT)) < set(NAMES), names


def test_prediction_enters_near_only_while_its_bound_is_finite() -> None:
    bounded = params.load(MixerParams, PARAMS_FILE, {"prediction_max_enter_m": 2.0})
    unbounded = params.load(MixerParams, PARAMS_FILE, {"prediction_max_enter_m": math.inf})
    assert "spiral_entry_near" in active_behaviours(bounded, ROBOT)
    assert "spiral_entry_near" not in active_behaviours(unbounded, ROBOT)
