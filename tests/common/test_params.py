"""Parameter files: each shipped file has exactly its dataclass's fields (each default is
defined once, there); overrides and profiles are checked and errors name what was wrong."""

import dataclasses
import tomllib
import typing

import pytest

from common import params
from common.params import ParamError, parse_override
from common.robot import ROBOT_FILE, Robot, load_robot
from services.detector.detection import PARAMS_FILE as DETECTOR_FILE
from services.detector.detection import DetectorParams
from services.ibvs.law import PARAMS_FILE as IBVS_FILE
from services.ibvs.law import IbvsParams
from services.laser_processing.processing import PARAMS_FILE as LASER_FILE
from services.laser_processing.processing import LaserParams
from services.mixer.model import PARAMS_FILE as MIXER_FILE
from services.mixer.model import MixerParams
from services.ros2_gateway.gateway import PARAMS_FILE as GATEWAY_FILE
from services.ros2_gateway.gateway import GatewayParams
from services.spiral.law import PARAMS_FILE as SPIRAL_FILE
from services.spiral.law import SpiralParams
from sim_bridge.params import PARAMS_FILE as SIM_FILE
from sim_bridge.params import SimParams
from sim_bridge.rooms import PARAMS_FILE as ROOMS_FILE
from sim_bridge.rooms import RoomParams

SHIPPED = [
    (Robot, ROBOT_FILE),
    (DetectorParams, DETECTOR_FILE),
    (IbvsParams, IBVS_FILE),
    (MixerParams, MIXER_FILE),
    (SpiralParams, SPIRAL_FILE),
    (GatewayParams, GATEWAY_FILE),
]
EVERY_CLASS = [
    *SHIPPED,
    (LaserParams, LASER_FILE),
    (SimParams, SIM_FILE),
    (RoomParams, ROOMS_FILE),
]


@pytest.mark.parametrize(("cls", "path"), SHIPPED, ids=lambda x: getattr(x, "__name__", ""))
def test_shipped_file_matches_its_dataclass(cls, path) -> None:
    raw = tomllib.loads(path.read_text())
    profiles = raw.pop("profile", {})
    assert set(raw) == {f.name for f in dataclasses.fields(cls)}
    for profile in params.PROFILES:
        assert isinstance(params.load(cls, path, profile=profile), cls)
        assert set(profiles.get(profile, {})) <= set(raw)


def test_no_field_has_a_default_in_code() -> None:
    for cls, _ in SHIPPED:
        for f in dataclasses.fields(cls):
            assert f.default is dataclasses.MISSING, f"{cls.__name__}.{f.name}"


def test_overrides_are_typed() -> None:
    spiral = params.load(SpiralParams, SPIRAL_FILE, ["d_star_m=1", "side=towards_target"])
    assert spiral.d_star_m == 1.0 and isinstance(spiral.d_star_m, float)
    assert spiral.side == "towards_target"
    assert parse_override("x=[1, 2]") == ("x", [1, 2])
    assert parse_override("flag=true") == ("flag", True)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("d_star=1", "unknown parameter 'd_star'"),
        ("d_star_m=far", "parameter 'd_star_m': expected float"),
        ("limit_omega=1", "parameter 'limit_omega': expected true or false"),
        ("d_star_m=-1", "parameter 'd_star_m': expected > 0"),
        ("side=left", "parameter 'side'"),
        ("noequals", "expected name=value"),
    ],
)
def test_bad_overrides_name_the_parameter(override: str, message: str) -> None:
    with pytest.raises(ParamError, match=message):
        params.load(SpiralParams, SPIRAL_FILE, [override])


def test_profile_table_replaces_defaults() -> None:
    default = params.load(SpiralParams, SPIRAL_FILE)
    thesis = params.load(SpiralParams, SPIRAL_FILE, profile="thesis")
    assert default.limit_omega and not thesis.limit_omega
    with pytest.raises(ParamError, match="profile 'fast'"):
        params.load(SpiralParams, SPIRAL_FILE, profile="fast")


def test_bad_files_name_the_file(tmp_path) -> None:
    bad = tmp_path / "spiral.toml"
    bad.write_text("d_star_m = [")
    with pytest.raises(ParamError, match="not valid TOML"):
        params.load(SpiralParams, bad)
    bad.write_text("d_star_m = 1.0\n")
    with pytest.raises(ParamError, match=r"spiral.toml: missing parameters"):
        params.load(SpiralParams, bad)
    with pytest.raises(ParamError, match="not found"):
        params.load(SpiralParams, tmp_path / "absent.toml")


def test_robot_description() -> None:
    robot = load_robot()
    assert robot.laser_angle_increment_rad == pytest.approx(2 * 1.9198 / 665)
    assert robot.camera_matrix[0, 2] == robot.camera_cx_px


def test_every_parameter_declares_what_values_make_sense() -> None:
    """Each number a Range (a list's items too), each string a OneOf; only switches (bool) and
    joint names declare nothing."""
    undeclared = []
    for cls, _ in EVERY_CLASS:
        hints = typing.get_type_hints(cls, include_extras=True)
        for name, rule in params.rules(cls).items():
            tp = hints[name]
            if typing.get_origin(tp) is list:
                (tp,) = typing.get_args(tp)  # the items'
                rule = next(iter(params.rules_of_type(tp)), None)
            base = typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp
            if base is bool or name.endswith("_joint"):
                continue
            expected = (params.OneOf, params.Matches) if base is str else params.Range
            if not isinstance(rule, expected):
                undeclared.append(f"{cls.__name__}.{name}")
    assert undeclared == []


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("fixed_enter_m=-5", "parameter 'fixed_enter_m': expected > 0, got -5.0"),
        ("on_spiral_tol_deg=400", "parameter 'on_spiral_tol_deg': expected >= 0 and <= 180"),
        ("criterion=fast", "parameter 'criterion': expected one of fixed, prediction"),
        ("arrive_px=nan", "parameter 'arrive_px': expected > 0, got nan"),
    ],
)
def test_a_value_out_of_range_is_refused_naming_it_and_its_source(override, message) -> None:
    with pytest.raises(ParamError) as error:
        params.load(MixerParams, MIXER_FILE, [override])
    assert str(error.value).startswith("--set: ")
    assert message in str(error.value)


def test_a_value_out_of_range_in_a_file_names_the_file(tmp_path) -> None:
    bad = tmp_path / "params.toml"
    bad.write_text(MIXER_FILE.read_text().replace("fixed_enter_m = 0.8", "fixed_enter_m = -5"))
    with pytest.raises(ParamError, match=f"{bad}: parameter 'fixed_enter_m': expected > 0"):
        params.load(MixerParams, bad)


@pytest.mark.parametrize("profile", params.PROFILES)
def test_every_shipped_file_and_profile_is_in_range(profile) -> None:
    for cls, path in EVERY_CLASS:
        params.load(cls, path, profile=profile)
