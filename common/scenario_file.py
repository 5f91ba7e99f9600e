"""Reading a scenario file's TOML tables with every field checked: one error type,
:class:`ScenarioError`, naming the file, the field (``obstacles[2].size``) and what was expected.
Shared by the goal (``[target]``, read by the controllers) and the sim's scenario loader."""

from __future__ import annotations

import math
from typing import Any

_MISSING = object()


class ScenarioError(ValueError):
    """A bad scenario: names the file, the field and what was expected."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source = source
        self.field = field
        self.reason = reason
        super().__init__(f"{source}: {field}: {reason}" if field else f"{source}: {reason}")


class Table:
    """Typed access to one TOML table; raises ScenarioError with the field's path. Call
    :meth:`finish` after reading every field, to reject unknown keys."""

    def __init__(self, source: str, path: str, data: Any) -> None:
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ScenarioError(source, path, f"expected a table, got {_kind(data)}")
        self.data = data
        self.read: set[str] = set()

    def where(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, reason: str) -> ScenarioError:
        return ScenarioError(self.source, self.where(name), reason)

    def get(self, name: str, expected: str, default: Any = _MISSING) -> Any:
        self.read.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.fail(name, f"missing field (expected {expected})")
        return default

    def number(self, name: str, positive: bool = False, default: Any = _MISSING) -> float:
        expected = "a number > 0" if positive else "a number"
        value = self.get(name, expected, default)
        if not _is_number(value) or (positive and not value > 0):
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return float(value)

    def integer(self, name: str, low: int, high: int) -> int:
        expected = f"an integer from {low} to {high}"
        value = self.get(name, expected)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return value

    def string(self, name: str, default: Any = _MISSING) -> str:
        value = self.get(name, "a string", default)
        if not isinstance(value, str):
            raise self.fail(name, f"expected a string, got {value!r}")
        return value

    def vector(self, name: str, length: int, positive: bool = False) -> tuple[float, ...]:
        expected = f"{length} numbers" + (" > 0" if positive else "")
        value = self.get(name, f"[{', '.join(['...'] * length)}], {expected}")
        if (
            not isinstance(value, list)
            or len(value) != length
            or not all(_is_number(v) and (not positive or v > 0) for v in value)
        ):
            raise self.fail(name, f"expected {expected}, got {value!r}")
        return tuple(float(v) for v in value)

    def table(self, name: str) -> Table:
        return Table(self.source, self.where(name), self.get(name, "a table"))

    def tables(self, name: str) -> list[Table]:
        value = self.get(name, "an array of tables", [])
        if not isinstance(value, list):
            raise self.fail(name, f"expected an array of tables ([[{name}]]), got {_kind(value)}")
        return [Table(self.source, f"{self.where(name)}[{i}]", v) for i, v in enumerate(value)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.read)
        if unknown:
            known = ", ".join(sorted(self.read))
            raise self.fail(unknown[0], f"unknown key (expected one of: {known})")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _kind(value: Any) -> str:
    return {dict: "a table", list: "an array", str: "a string"}.get(type(value), repr(value))
