"""The render worker (issue 12): frames rendered off the tick's critical path from a copy of
the state are the frames an in-line render of that state gives, pixel for pixel, in order."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from common import params
from common.messages import Image
from sim_bridge import realism
from sim_bridge.params import PARAMS_FILE as SIM_PARAMS_FILE
from sim_bridge.params import SimParams
from sim_bridge.render import Frame, RenderWorker
from sim_bridge.scenario import load_scenario


def drive(sim, ticks: int) -> None:
    for k in range(ticks):
        sim.set_cmd_vel(0.4, 0.5)
        sim.set_head_target(0.02 * k)
        sim.advance()


@pytest.mark.parametrize(
    ("depth", "errors"),
    [(False, False), (True, False), (False, True)],
    ids=["image", "image+depth", "image+realism"],
)
def test_the_worker_renders_the_captured_state_as_an_in_line_render_does(
    make_sim, robot, sim_params, depth, errors
) -> None:
    """Each capture is rendered after the sim has stepped on (the copy, not the live state),
    and equals the in-line render of the state at the capture, pixel for pixel: with the
    ``--realism`` set too (its noise drawn for the frame's stamp, its blur from the copy's
    velocities)."""
    p = params.load(SimParams, SIM_PARAMS_FILE, realism.settings()) if errors else sim_params
    sim = make_sim(load_scenario("table_chair"), camera=True, depth=depth, params=p)
    got: list[tuple[str, Image]] = []
    release = threading.Event()

    def deliver(kind: str, image: Image) -> None:
        release.wait()  # the worker renders only once the sim has moved on
        got.append((kind, image))

    worker = RenderWorker(
        sim.model, robot, deliver, depth=depth, slots=3, drop_when_busy=False, params=p
    )
    expected: list[tuple[str, np.ndarray]] = []
    try:
        for _ in range(3):
            drive(sim, 7)
            expected.append(("image", sim.render_image().to_array()))
            if depth:
                expected.append(("depth", sim.render_depth().to_array()))
            assert worker.capture(sim.data, Frame(sim.time_ns, True, depth))
        drive(sim, 20)
        release.set()
    finally:
        worker.close()
    assert [kind for kind, _ in got] == [kind for kind, _ in expected]
    stamps = sorted({image.header.stamp.ns for _, image in got})
    assert len(stamps) == 3
    for (kind, image), (_, pixels) in zip(got, expected, strict=True):
        assert image.encoding == (Image.DEPTH_ENCODING if kind == "depth" else "rgb8")
        np.testing.assert_array_equal(image.to_array(), pixels)


def test_a_busy_worker_drops_frames_only_when_told_to(make_sim, robot) -> None:
    sim = make_sim(load_scenario("empty"), camera=False)
    release = threading.Event()
    worker = RenderWorker(
        sim.model, robot, lambda *_: release.wait(), depth=False, slots=1, drop_when_busy=True
    )
    try:
        assert worker.capture(sim.data, Frame(0, True, False))
        assert not worker.capture(sim.data, Frame(10, True, False))  # the one copy is in use
        assert worker.dropped == 1
    finally:
        release.set()
        worker.close()


def test_a_worker_that_failed_says_so_at_the_next_capture(make_sim, robot) -> None:
    sim = make_sim(load_scenario("empty"), camera=False)

    def deliver(kind: str, image: Image) -> None:
        raise ConnectionError("publisher closed")

    worker = RenderWorker(sim.model, robot, deliver, depth=False, slots=1, drop_when_busy=False)
    try:
        worker.capture(sim.data, Frame(0, True, False))
        with pytest.raises(RuntimeError, match=r"render worker stopped.*publisher closed"):
            worker.capture(sim.data, Frame(10, True, False))
    finally:
        worker.close()


def test_a_deferred_sim_says_what_to_render_at_the_ticks_it_would_render(make_sim) -> None:
    scenario = load_scenario("box")
    inline = make_sim(scenario, camera=True, depth=True)
    deferred = make_sim(scenario, camera=True, depth=True, defer_render=True)
    for _ in range(40):
        a, b = inline.step(), deferred.step()
        assert a.clock == b.clock
        assert b.image is None and b.depth is None
        due = (a.image is not None, a.depth is not None)
        assert (b.frame is None) == (due == (False, False))
        if b.frame is not None:
            assert (b.frame.stamp_ns, b.frame.image, b.frame.depth) == (b.clock.ns, *due)
