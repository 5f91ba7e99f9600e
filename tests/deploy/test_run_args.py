"""`reactive-nav run`, `suite` and `demo` before anything starts (issue 11): a bad ``--set`` is
refused with its own error, ``--criterion`` and ``--set mixer.criterion`` are one setting, the
help says what there is, and the last line says where the report is. No process starts here:
``Processes.start`` is replaced by one that refuses (or records and refuses)."""

from __future__ import annotations

import importlib.metadata
import json
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

import services.mixer.node
from common.node import CLOCK_MODES
from common.params import PROFILES
from deploy import cli, demo, run, suite
from deploy.launch import Processes
from services.mixer.model import CRITERIA
from sim_bridge.scenario import catalogue, resolve

SCENE = "empty"  # the lightest scene: the tag alone


class StartRefusedError(RuntimeError):
    """What the replaced ``Processes.start`` raises: the run ends as an error, recorded."""


@pytest.fixture
def no_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any process start fails the test."""

    def start(self: Processes, name: str, command: Sequence[str], env: Any = None) -> None:
        raise AssertionError(f"{name} was started")

    monkeypatch.setattr(Processes, "start", start)


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> dict[str, list[str]]:
    """The command lines the run would start, by service, none started; the sim's (the last)
    ends the run."""
    commands: dict[str, list[str]] = {}

    def start(self: Processes, name: str, command: Sequence[str], env: Any = None) -> None:
        commands[name] = list(command)
        if name == "sim":
            raise StartRefusedError("not started (test)")

    monkeypatch.setattr(Processes, "start", start)
    return commands


def settings_of(command: Sequence[str]) -> list[str]:
    return [command[i + 1] for i, arg in enumerate(command) if arg == "--set"]


# --- item 2: --set checked before anything starts ----------------------------------------------


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("mixer.no_such_param=1", "unknown parameter 'no_such_param'"),
        ("mixer.fixed_enter_m=abc", "parameter 'fixed_enter_m': expected float, got 'abc'"),
    ],
    ids=["unknown", "wrong-type"],
)
def test_run_refuses_a_bad_set_before_anything_starts(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str], setting: str, expected: str
) -> None:
    out = tmp_path / "out"
    assert run.main(["--scenario", "armchair", "--set", setting, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "mixer" in err and expected in err, err
    assert "not alive" not in err
    assert not out.exists()  # no metrics.json, no report.png of a run that never ran


def test_suite_refuses_a_bad_set_before_any_scenario_runs(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "suite"
    assert suite.main(["--set", "mixer.no_such_param=1", "--out", str(out)]) == 2
    assert "unknown parameter 'no_such_param'" in capsys.readouterr().err
    assert not out.exists()


def overlapping_scene(folder: Path) -> Path:
    """The empty scene with a box on the robot's start: the sim would refuse it."""
    folder.mkdir()
    path = folder / "overlap.toml"
    obstacle = '[[obstacles]]\ntype = "box"\nposition = [0.1, 0.0]\nsize = [0.4, 0.4, 0.5]\n'
    path.write_text(resolve(SCENE).read_text() + "\n" + obstacle)
    return path


def test_run_and_suite_refuse_an_overlapping_scene_before_anything_starts(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = overlapping_scene(tmp_path / "rooms")
    assert run.main(["--scenario", str(scene), "--out", str(tmp_path / "run")]) == 2
    assert "overlaps the robot's start footprint" in capsys.readouterr().err
    argv = ["--rooms", str(scene.parent), "--out", str(tmp_path / "suite")]
    assert suite.main(argv) == 2
    assert "overlaps the robot's start footprint" in capsys.readouterr().err
    assert not (tmp_path / "run").exists() and not (tmp_path / "suite").exists()


def test_up_refuses_a_scene_of_several_robots(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["up", "--scenario", "swap_doorway", "--run-dir", str(tmp_path / "up")]
    assert cli.main(argv) == 2
    assert "several robots" in capsys.readouterr().err
    assert not (tmp_path / "up").exists()


# --- item 3: one source of truth for the criterion ---------------------------------------------


def test_set_mixer_criterion_is_the_criterion_when_criterion_is_not_given(
    started: dict[str, list[str]], tmp_path: Path
) -> None:
    config = run.RunConfig(
        SCENE, tmp_path, overrides=["mixer.criterion=fixed"], progress=False, report=False
    )
    result = run.run_scenario(config)
    assert settings_of(started["mixer"]) == ["criterion=fixed"]
    assert result["criterion"] == "fixed"
    assert json.loads((tmp_path / "metrics.json").read_text())["criterion"] == "fixed"


def test_criterion_flag_reaches_the_mixer_and_the_record(
    started: dict[str, list[str]], tmp_path: Path
) -> None:
    config = run.RunConfig(SCENE, tmp_path, criterion="fixed", progress=False, report=False)
    assert run.run_scenario(config)["criterion"] == "fixed"
    assert settings_of(started["mixer"]) == ["criterion=fixed"]


def test_without_either_the_criterion_is_the_mixers_default(
    started: dict[str, list[str]], tmp_path: Path
) -> None:
    result = run.run_scenario(run.RunConfig(SCENE, tmp_path, progress=False, report=False))
    assert result["criterion"] == "prediction"  # services/mixer/params.toml
    assert settings_of(started["mixer"]) == []


def test_criterion_and_set_that_disagree_are_refused(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["--scenario", SCENE, "--criterion", "prediction", "--set", "mixer.criterion=fixed"]
    assert run.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--criterion prediction" in err and "--set mixer.criterion=fixed" in err, err
    assert not out.exists()


def test_criterion_and_set_that_agree_are_one_setting(
    started: dict[str, list[str]], tmp_path: Path
) -> None:
    config = run.RunConfig(
        SCENE,
        tmp_path,
        criterion="fixed",
        overrides=["mixer.criterion=fixed"],
        progress=False,
        report=False,
    )
    assert run.run_scenario(config)["criterion"] == "fixed"
    assert settings_of(started["mixer"]) == ["criterion=fixed"]


def test_suite_runs_the_criterion_set_gives_and_refuses_a_conflict(
    no_start: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert suite.criteria_of(None, ["mixer.criterion=fixed"]) == ["fixed"]
    assert suite.criteria_of(None, []) == list(CRITERIA)
    assert suite.criteria_of("both", []) == list(CRITERIA)
    out = tmp_path / "suite"
    argv = ["--criterion", "both", "--set", "mixer.criterion=fixed", "--out", str(out)]
    assert suite.main(argv) == 2
    assert "--set mixer.criterion=fixed" in capsys.readouterr().err
    assert not out.exists()


# --- item 6: help and version ------------------------------------------------------------------


def test_service_help_shows_the_whole_description(capsys: pytest.CaptureFixture[str]) -> None:
    last_line = services.mixer.node.__doc__.strip().splitlines()[-1]
    with pytest.raises(SystemExit) as exit_:
        cli.main(["service", "mixer", "--help"])
    assert exit_.value.code == 0
    assert last_line in capsys.readouterr().out


def test_run_help_describes_every_option_and_lists_what_there_is(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parser = run.run_parser("run")
    undescribed = [a.dest for a in parser._actions if not a.help]
    assert undescribed == []
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    text = capsys.readouterr().out
    lines = {line.strip() for line in text.splitlines()}
    assert set(catalogue()) <= lines  # one scene a line
    for name in (*CRITERIA, *CLOCK_MODES, *PROFILES):
        assert name in text, name


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == (
        f"reactive-nav {importlib.metadata.version('reactive-nav')}"
    )


def test_version_without_the_package_installed_is_pyprojects(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def not_installed(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    project = tomllib.loads(cli.PYPROJECT.read_text())["project"]
    assert cli.version() == project["version"]


# --- item 7: demo prints the report's path -----------------------------------------------------


def test_demo_prints_the_reports_path(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def fake_run(config: run.RunConfig) -> dict[str, Any]:
        return {"scenario": "armchair", "outcome": "arrived", "time_to_goal_s": 60.0, "error": None}

    monkeypatch.setattr(run, "run_scenario", fake_run)
    out = tmp_path / "demo"
    assert demo.main(["--out", str(out)]) == 0
    assert str(out / "report.png") in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "expected"),
    [([], None), (["--compose"], "all"), (["--compose", "controllers"], "controllers")],
)
def test_a_bare_compose_is_every_service(flags: list[str], expected: str | None) -> None:
    assert run.run_parser("run").parse_args(["--scenario", SCENE, *flags]).compose == expected


class RecordingProcesses:
    def __init__(self) -> None:
        self.started: list[str] = []

    def start(self, name: str, _command: Sequence[str]) -> None:
        self.started.append(name)


@pytest.mark.parametrize(
    ("compose", "processes", "composed"),
    [
        (None, [*run.SERVICE_MODULES], []),
        ("all", ["composed"], [*run.SERVICE_MODULES]),
        ("controllers", ["composed", "sim"], [*run.CONTROLLERS]),
    ],
)
def test_compose_puts_its_group_in_one_process_started_first(
    tmp_path: Path, compose: str | None, processes: list[str], composed: list[str]
) -> None:
    """The composed group starts before the processes of its own (the sim last, as it waits for
    the others' liveliness), with each service's flags in the spec as separate processes get
    them."""
    commands = {
        name: [*run.SERVICE_ENTRY, name, "--namespace", "x"] for name in run.SERVICE_MODULES
    }
    recording = RecordingProcesses()
    run.start_services(recording, commands, run.RunConfig(SCENE, tmp_path, compose=compose))
    assert recording.started == processes
    spec = tmp_path / "compose.json"
    if composed:
        services = json.loads(spec.read_text())["services"]
        assert list(services) == composed
        assert services[composed[0]] == ["--namespace", "x"]
    else:
        assert not spec.exists()
