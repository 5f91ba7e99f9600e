"""The report draws every part of the path: each controller the mixer can name has a colour."""

from __future__ import annotations

import itertools

from common.topics import MODE_IBVS, MODE_SPIRAL
from deploy.report import CONTROLLER_COLOURS
from services.mixer.model import MixerOutput


def test_every_controller_the_mixer_names_has_a_colour() -> None:
    named = set()
    for mode, arrived, searching, stale, gap in itertools.product(
        (MODE_IBVS, MODE_SPIRAL), (False, True), (False, True), (False, True), (False, True)
    ):
        out = MixerOutput(
            0.0, 0.0, 0.0, 0, mode, arrived, False, 0.0, False, searching, False, stale, gap
        )
        named.add(out.controller)
    assert named == {"ibvs", "spiral", "search", "gap", "stale", "stop"}
    assert named <= CONTROLLER_COLOURS.keys()


def test_the_report_names_what_it_draws() -> None:
    """A small record through the report: the map's legend names the start, the end, the goal
    pose and the laser's and depth's returns apart; the state axis names the states; the
    corner error has its own panel with the arrival threshold; the title says what arrived
    means."""
    import math

    from common.robot import load_robot
    from common.topics import MIXER_STATES
    from deploy.record import Record
    from deploy.report import report_figure
    from sim_bridge.scenario import load_scenario

    record = Record()
    for i in range(300):
        t = i * 0.01
        record.truth.append((t, 0.01 * i, 0.0, 0.0, 0.0, 0.2, 0.0, 1.0, 0))
        record.status.append(
            (t, i // 100, "ibvs" if i < 100 else "spiral", 1.0, 50.0 - i / 10, False)
        )
        record.commands.append((t, 0.2, 0.0))
        record.centers.append((t, 1.0, 0.0))
    record.returns["laser"].update({(40, 0), (40, 1)})
    record.returns["depth"].update({(38, -2), (38, 2)})
    result = {
        "criterion": "fixed",
        "profile": "default",
        "clock": "lockstep",
        "outcome": "arrived",
        "time_to_goal_s": 2.99,
        "path_length_m": 2.99,
        "min_clearance_m": 1.0,
        "final_pose_error_m": 0.05,
        "final_pose_error_deg": 1.0,
    }
    fig = report_figure(load_scenario("armchair"), record, result, load_robot())
    ax_map, _, ax_state, _, _, ax_err = fig.axes[:6]
    labels = set(ax_map.get_legend_handles_labels()[1])
    assert {"start", "end", "goal pose", "laser returns", "depth returns"} <= labels
    states = [tick.get_text() for tick in ax_state.get_yticklabels()]
    assert all(any(name in text for text in states) for name in MIXER_STATES.values())
    assert ax_err.get_ylabel() == "corner error (px)"
    assert "within 5 px of s* for 1 s" in ax_map.get_title()
    assert not math.isnan(ax_err.get_lines()[0].get_ydata()[0])
