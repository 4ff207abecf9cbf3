"""Strict reading of TOML tables: unknown keys, wrong types and bad values name their key.

A typo must not be silently ignored (scenarios.md), so every table is read through
:class:`Table`, which rejects keys it was not asked for and checks each value's type.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

from ..errors import ConfigError, choices_text

_MISSING = object()


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


class Table:
    """One TOML table at dotted ``path`` whose keys must all be in ``allowed``."""

    def __init__(self, data: Any, path: str, allowed: Iterable[str]):
        self.path = path
        self.allowed = tuple(allowed)
        if not isinstance(data, dict):
            raise ConfigError(path, data, f"must be a table{self._shape()}, not {_type_name(data)}")
        self.data = data
        for key in data:
            if key not in self.allowed:
                raise ConfigError(self.key(key), data[key],
                                  f"unknown key; allowed keys are {choices_text(self.allowed)}")

    def _shape(self) -> str:
        """How the table is written, for an error: its TOML section and keys."""
        if not self.path or not self.allowed:
            return ""
        section = f"[{self.path}] " if "[" not in self.path else ""
        return f" ({section}with keys among {choices_text(self.allowed)})"

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise ConfigError(self.key(name), None, "is required")
        return default

    def number(self, name: str, default: Any = _MISSING, *, minimum: float | None = None,
               maximum: float | None = None, exclusive_minimum: float | None = None,
               unit: str = "") -> float | None:
        """A number; with bounds on both sides a violation reads ``must be in [lo, hi] unit``."""
        value = self.raw(name, default)
        if value is None and default is None and name not in self.data:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(self.key(name), value, f"must be a number, not {_type_name(value)}")
        if not math.isfinite(value):
            raise ConfigError(self.key(name), value, "must be finite")
        lo = exclusive_minimum if exclusive_minimum is not None else minimum
        too_low = ((exclusive_minimum is not None and value <= exclusive_minimum)
                   or (minimum is not None and value < minimum))
        too_high = maximum is not None and value > maximum
        if (too_low or too_high) and lo is not None and maximum is not None:
            left = "(" if exclusive_minimum is not None else "["
            raise ConfigError(self.key(name), value, f"must be in {left}{lo:g}, {maximum:g}]{_unit(unit)}")
        if too_low:
            sign = ">" if exclusive_minimum is not None else ">="
            raise ConfigError(self.key(name), value, f"must be {sign} {lo:g}{_unit(unit)}")
        if too_high:
            raise ConfigError(self.key(name), value, f"must be <= {maximum:g}{_unit(unit)}")
        return float(value)

    def integer(self, name: str, default: Any = _MISSING, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(self.key(name), value, f"must be an integer, not {_type_name(value)}")
        if minimum is not None and maximum is not None and not minimum <= value <= maximum:
            raise ConfigError(self.key(name), value, f"must be an integer in [{minimum}, {maximum}]")
        if minimum is not None and value < minimum:
            raise ConfigError(self.key(name), value, f"must be an integer >= {minimum}")
        if maximum is not None and value > maximum:
            raise ConfigError(self.key(name), value, f"must be an integer <= {maximum}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise ConfigError(self.key(name), value, f"must be true or false, not {_type_name(value)}")
        return value

    def string(self, name: str, default: Any = _MISSING, choices: Iterable[str] | None = None) -> str | None:
        value = self.raw(name, default)
        if value is None and name not in self.data:
            return None
        if not isinstance(value, str):
            raise ConfigError(self.key(name), value, f"must be a string, not {_type_name(value)}")
        if choices is not None:
            choices = tuple(choices)
            if value not in choices:
                raise ConfigError(self.key(name), value, f"must be one of {choices_text(choices)}")
        return value

    def vector(self, name: str, default: Any = _MISSING, size: int | None = None, *,
               minimum: float | None = None, maximum: float | None = None, max_norm: float | None = None,
               unit: str = "", allow_scalar: bool = False) -> np.ndarray | None:
        """A list of numbers; ``minimum``/``maximum`` bound every entry, ``max_norm`` the
        Euclidean norm (a force, a position)."""
        value = shown = self.raw(name, default)
        if value is None and name not in self.data:
            return None
        if allow_scalar and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * (size or 1)
        if not isinstance(value, (list, tuple, np.ndarray)) or any(
                isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) for v in value):
            raise ConfigError(self.key(name), shown, "must be a list of numbers"
                              + (f" ({size} entries)" if size else ""))
        arr = np.asarray(value, dtype=float)
        if size is not None and arr.size != size:
            raise ConfigError(self.key(name), shown, f"must have {size} entries, has {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(self.key(name), shown, "must be finite")
        if minimum is not None and maximum is not None and np.any((arr < minimum) | (arr > maximum)):
            raise ConfigError(self.key(name), shown, f"every entry must be in [{minimum:g}, {maximum:g}]"
                              f"{_unit(unit)}")
        if minimum is not None and np.any(arr < minimum):
            raise ConfigError(self.key(name), shown, f"every entry must be >= {minimum:g}{_unit(unit)}")
        if maximum is not None and np.any(arr > maximum):
            raise ConfigError(self.key(name), shown, f"every entry must be <= {maximum:g}{_unit(unit)}")
        if max_norm is not None and float(np.linalg.norm(arr)) > max_norm:
            raise ConfigError(self.key(name), shown, f"its norm {float(np.linalg.norm(arr)):.4g} must be <= "
                              f"{max_norm:g}{_unit(unit)}")
        return arr

    def names(self, name: str, default: Any = _MISSING) -> tuple[str, ...]:
        value = self.raw(name, default)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(self.key(name), value, "must be a list of strings")
        return tuple(value)

    def table(self, name: str, allowed: Iterable[str]) -> "Table":
        return Table(self.data.get(name, {}), self.key(name), allowed)

    def array_of_tables(self, name: str) -> list[tuple[str, dict]]:
        value = self.data.get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ConfigError(self.key(name), value, f"must be an array of tables ([[{name}]])")
        return [(f"{self.key(name)}[{i}]", item) for i, item in enumerate(value)]
