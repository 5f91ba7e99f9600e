"""Parameters: one TOML file per service holds every default, once.

A service declares its parameters as a frozen dataclass with no defaults (the names and types);
the values come only from its TOML file, then from a profile's table, then from ``--set
name=value`` overrides on the command line. A name the dataclass does not declare, a name the
file lacks, or a value of the wrong type raises :class:`ParamError` naming it and its source.

Every field also says what values make sense, as ``Annotated`` metadata: a :class:`Range` for a
number (``Positive``, ``NonNegative``, ... or one of its own), a :class:`OneOf` for a string;
a value outside is the same clear error, whichever source it came from. ``check()`` methods keep
only what involves several parameters.

A file may hold ``[profile.NAME]`` tables whose keys replace the defaults when that profile is
chosen (the ``thesis`` profile turns each remedy of the ``default`` profile off:
docs/design.md#profiles).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, TypeVar

T = TypeVar("T")
PROFILES = ("default", "thesis")


class ParamError(ValueError):
    """A bad parameter: names the parameter, where it came from and what was expected."""


@dataclass(frozen=True)
class Range:
    """The numbers a parameter may take: each bound None (none) or inclusive (``ge``, ``le``)
    or strict (``gt``, ``lt``); NaN never. Infinity passes an open upper bound (a remedy
    turned off by an infinite distance)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    def problem(self, value: float) -> str | None:
        """What is wrong with ``value`` ("expected > 0"), or None."""
        bounds = []
        ok = not math.isnan(value)
        for op, bound, holds in (
            (">=", self.ge, lambda b: value >= b),
            (">", self.gt, lambda b: value > b),
            ("<=", self.le, lambda b: value <= b),
            ("<", self.lt, lambda b: value < b),
        ):
            if bound is not None:
                bounds.append(f"{op} {bound:g}")
                ok = ok and holds(bound)
        return None if ok else f"expected {' and '.join(bounds) or 'a number'}"


@dataclass(frozen=True)
class OneOf:
    """The strings a parameter may take."""

    values: tuple[str, ...]

    def problem(self, value: str) -> str | None:
        return None if value in self.values else f"expected one of {', '.join(self.values)}"


@dataclass(frozen=True)
class Matches:
    """The strings a parameter may take, by a regular expression that the whole must match;
    ``what`` says in words what they are (the error names it)."""

    pattern: str
    what: str

    def problem(self, value: str) -> str | None:
        return None if re.fullmatch(self.pattern, value) else f"expected {self.what}"


# A ROS name: "/"-separated tokens of letters, digits and '_' (a namespace may be "" or "/")
RosName = Annotated[
    str, Matches(r"/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*", "a ROS name")
]
RosNamespace = Annotated[
    str, Matches(r"/?|/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*", "a ROS namespace")
]

Positive = Annotated[float, Range(gt=0)]
NonNegative = Annotated[float, Range(ge=0)]
PositiveInt = Annotated[int, Range(gt=0)]
NonNegativeInt = Annotated[int, Range(ge=0)]
Degrees = Annotated[float, Range(ge=0, le=180)]  # a tolerance or margin, not a heading
Fraction = Annotated[float, Range(ge=0, le=1)]
Finite = Annotated[float, Range(gt=-math.inf, lt=math.inf)]


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp)


def _coerce(name: str, value: Any, tp: Any, source: str) -> Any:
    """``value`` as type ``tp`` (int is accepted for float) and within what ``tp``'s
    ``Annotated`` metadata allows, or ParamError."""
    if typing.get_origin(tp) is Annotated:
        value = _coerce(name, value, typing.get_args(tp)[0], source)
        for rule in rules_of_type(tp):
            problem = rule.problem(value)
            if problem is not None:
                raise ParamError(f"{source}: parameter {name!r}: {problem}, got {value!r}")
        return value
    origin = typing.get_origin(tp)
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ParamError(f"{source}: parameter {name!r}: expected a list, got {value!r}")
        return [_coerce(f"{name}[{i}]", v, item_tp, source) for i, v in enumerate(value)]
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if tp is bool and not isinstance(value, bool):
        raise ParamError(f"{source}: parameter {name!r}: expected true or false, got {value!r}")
    if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
        raise ParamError(f"{source}: parameter {name!r}: expected {_type_name(tp)}, got {value!r}")
    return value


def parse_override(text: str) -> tuple[str, Any]:
    """``name=value`` with value in TOML syntax (``0.5``, ``true``, ``[1, 2]``, ``"s"``); a bare
    word that is not TOML is taken as a string."""
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ParamError(f"--set {text!r}: expected name=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return name, value


def read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ParamError(f"{path}: parameter file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{path}: not valid TOML ({exc})") from None


def load(
    cls: type[T],
    path: Path,
    overrides: Iterable[str] | Mapping[str, Any] = (),
    profile: str = "default",
) -> T:
    """Build ``cls`` from the TOML file at ``path``, a profile and overrides."""
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    raw = read_toml(path)
    profiles = raw.pop("profile", {})
    values: dict[str, Any] = {}

    def apply(items: Iterable[tuple[str, Any]], source: str) -> None:
        for name, value in items:
            if name not in fields:
                known = ", ".join(sorted(fields))
                raise ParamError(f"{source}: unknown parameter {name!r} (known: {known})")
            values[name] = _coerce(name, value, fields[name], source)

    apply(raw.items(), str(path))
    missing = sorted(set(fields) - set(values))
    if missing:
        raise ParamError(f"{path}: missing parameters {', '.join(missing)}")
    if profile not in PROFILES:
        raise ParamError(f"profile {profile!r}: expected one of {', '.join(PROFILES)}")
    if profile != "default":
        apply(profiles.get(profile, {}).items(), f"{path} [profile.{profile}]")
    items = overrides.items() if isinstance(overrides, Mapping) else map(parse_override, overrides)
    apply(items, "--set")
    params = cls(**values)
    check = getattr(params, "check", None)
    if check is not None:
        check()
    return params


def replace(params: T, **changes: Any) -> T:
    """A copy of ``params`` with some values changed, type-checked as overrides are."""
    hints = typing.get_type_hints(type(params), include_extras=True)
    checked = {k: _coerce(k, v, hints[k], "replace") for k, v in changes.items()}
    return dataclasses.replace(params, **checked)  # type: ignore[type-var]


def rules_of_type(tp: Any) -> list[Range | OneOf]:
    """What an ``Annotated`` type declares its values may be (none for a plain type)."""
    declared = typing.get_args(tp)[1:] if typing.get_origin(tp) is Annotated else ()
    return [r for r in declared if isinstance(r, Range | OneOf | Matches)]


def rules(cls: type) -> dict[str, Range | OneOf | Matches | None]:
    """Each field of a parameters class and what it declares it may take (None: nothing)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return {f.name: next(iter(rules_of_type(hints[f.name])), None) for f in dataclasses.fields(cls)}


def positive(params: Any, *names: str) -> None:
    """ParamError unless every named parameter is > 0."""
    for name in names:
        if not getattr(params, name) > 0:
            raise ParamError(f"parameter {name!r}: expected > 0, got {getattr(params, name)!r}")


def as_dict(params: Any) -> dict[str, Any]:
    return dataclasses.asdict(params)


__all__ = [
    "PROFILES",
    "Degrees",
    "Finite",
    "Fraction",
    "Matches",
    "NonNegative",
    "NonNegativeInt",
    "OneOf",
    "ParamError",
    "Positive",
    "PositiveInt",
    "Range",
    "RosName",
    "RosNamespace",
    "as_dict",
    "load",
    "parse_override",
    "positive",
    "replace",
    "rules",
    "rules_of_type",
]
