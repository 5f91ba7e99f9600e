"""Reproducible installs (issue 13, item 4): requirements.lock pins every dependency of the
pyproject, within its ranges, and `make setup` installed exactly those versions here."""

from __future__ import annotations

import importlib.metadata
import tomllib
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]


def locked() -> list[Requirement]:
    lines = (ROOT / "requirements.lock").read_text().splitlines()
    return [Requirement(line) for line in lines if line and not line.startswith((" ", "#"))]


def for_here(requirements: list[Requirement]) -> dict[str, str]:
    """name -> the pinned version, of the lines whose marker holds on this machine."""
    env = default_environment()
    pins = {}
    for r in requirements:
        if r.marker is None or r.marker.evaluate(env):
            (spec,) = r.specifier
            pins[canonicalize_name(r.name)] = spec.version
    return pins


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [
        Requirement(d) for d in project["dependencies"] + project["optional-dependencies"]["test"]
    ]


def test_every_line_pins_one_exact_version() -> None:
    for r in locked():
        assert [s.operator for s in r.specifier] == ["=="], str(r)


def test_the_lock_pins_every_declared_dependency_within_its_range() -> None:
    pins = for_here(locked())
    for r in declared():
        name = canonicalize_name(r.name)
        assert name in pins, f"{r.name} is not in requirements.lock (make lock)"
        assert r.specifier.contains(pins[name], prereleases=True), f"{name} {pins[name]} {r}"


def test_the_installed_versions_are_the_locked_ones() -> None:
    wrong = {}
    for name, version in for_here(locked()).items():
        installed = importlib.metadata.version(name)
        if installed != version:
            wrong[name] = (installed, version)
    assert wrong == {}, "installed, locked: run make setup"
