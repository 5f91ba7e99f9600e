"""``reactive-nav scene``: both pictures, the tag found in the camera's; a clear error for a bad
file. And the tick benchmark's figures."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np

from deploy.cli import main as cli_main
from sim_bridge import preview
from sim_bridge.bench import bench_tick
from sim_bridge.scenario import CATALOGUE_DIR, load_scenario
from sim_bridge.sim import Simulation


def test_scene_armchair_writes_both_pictures(tmp_path: Path) -> None:
    assert cli_main(["scene", "armchair", "--out", str(tmp_path)]) == 0
    top = cv2.imread(str(tmp_path / "top.png"))
    cam = cv2.imread(str(tmp_path / "camera.png"))
    assert top is not None and top.shape[1] >= 800 and top.std() > 10
    assert cam is not None and cam.shape == (480, 640, 3) and cam.std() > 10
    red = (cam[..., 2] == 255) & (cam[..., 1] == 0) & (cam[..., 0] == 0)
    assert red.sum() > 50  # the detected corners drawn


def test_camera_view_detects_the_tag_where_the_corners_are_drawn(robot, sim_params) -> None:
    with Simulation(load_scenario("armchair"), robot, sim_params) as sim:
        image, corners = preview.camera_view(sim)
    assert corners is not None and corners.shape == (4, 2)
    u, v = np.round(corners[0]).astype(int)
    assert tuple(image[v - 4, u]) == (255, 0, 0)  # on the circle drawn round corner 0


def test_bad_scenario_is_exit_2_naming_file_and_field(tmp_path: Path, caplog) -> None:
    bad = tmp_path / "bad.toml"
    text = (CATALOGUE_DIR / "box.toml").read_text(encoding="utf-8")
    bad.write_text(text.replace('type = "box"', 'type = "pyramid"'), encoding="utf-8")
    with caplog.at_level(logging.ERROR):
        assert preview.main([str(bad), "--out", str(tmp_path / "out")]) == 2
    assert f"{bad}: obstacles[0].type: expected one of" in caplog.text
    assert not (tmp_path / "out").exists()
    assert preview.main(["no_such_scene", "--out", str(tmp_path / "out")]) == 2


def test_bench_tick_reports_medians_in_ms() -> None:
    figures = bench_tick(n_ticks=5)
    assert set(figures) == {"physics", "laser", "render"}
    assert all(0 < figures[k] < 1000 for k in figures)
