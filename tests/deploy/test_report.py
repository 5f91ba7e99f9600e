"""The report draws every part of the path: each controller the mixer can name has a colour."""

from __future__ import annotations

import itertools

from common.topics import MODE_IBVS, MODE_SPIRAL
from deploy.report import CONTROLLER_COLOURS
from services.mixer.criteria import MixerOutput


def test_every_controller_the_mixer_names_has_a_colour() -> None:
    named = set()
    for mode, arrived, searching, stale in itertools.product(
        (MODE_IBVS, MODE_SPIRAL), (False, True), (False, True), (False, True)
    ):
        out = MixerOutput(
            0.0, 0.0, 0.0, 0, mode, arrived, False, 0.0, False, searching, False, stale
        )
        named.add(out.controller)
    assert named == {"ibvs", "spiral", "search", "stale", "stop"}
    assert named <= CONTROLLER_COLOURS.keys()
