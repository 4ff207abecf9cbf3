"""Validation helpers shared by every configuration dataclass.

Each helper returns the validated (and normalised) value or raises :class:`ConfigError`
naming the field, the value and the allowed range.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .errors import ConfigError, choices_text


def real(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(field, value, "must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(field, value, "must be finite")
    return value


def positive(field: str, value: Any) -> float:
    number = real(field, value)
    if number <= 0.0:
        raise ConfigError(field, value, "must be > 0")
    return number


def non_negative(field: str, value: Any) -> float:
    number = real(field, value)
    if number < 0.0:
        raise ConfigError(field, value, "must be >= 0")
    return number


def in_range(field: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
             hi_open: bool = False) -> float:
    number = real(field, value)
    ok_lo = number > lo if lo_open else number >= lo
    ok_hi = number < hi if hi_open else number <= hi
    if not (ok_lo and ok_hi):
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ConfigError(field, value, f"must be in {left}{lo:g}, {hi:g}{right}")
    return number


def integer(field: str, value: Any, minimum: int | None = None, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(field, value, "must be an integer")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ConfigError(field, value, f"must be an integer >= {minimum}")
    if maximum is not None and value > maximum:
        raise ConfigError(field, value, f"must be an integer <= {maximum}")
    return value


def boolean(field: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(field, value, "must be true or false")
    return bool(value)


def choice(field: str, value: Any, choices: Iterable[Any]) -> Any:
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(field, value, f"must be one of {choices_text(choices)}")
    return value


def vector(field: str, value: Any, size: int | None = None, *, minimum: float | None = None,
           positive_only: bool = False, allow_scalar: bool = False) -> np.ndarray:
    """A finite float vector, optionally of a given size and with a lower bound.

    Entries must be numbers (not booleans or strings); a single number stands for every
    entry only with ``allow_scalar``.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ConfigError(field, value, "must be a list of numbers")
        arr = value.astype(float)
    elif isinstance(value, (list, tuple)):
        if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
                   for v in value):
            raise ConfigError(field, value, "must be a list of numbers")
        arr = np.asarray(value, dtype=float)
    elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        if not (allow_scalar and size is not None):
            raise ConfigError(field, value, "must be a list of numbers" + (f" ({size} entries)" if size else ""))
        arr = np.full(size, float(value))
    else:
        raise ConfigError(field, value, "must be a list of numbers")
    if arr.ndim != 1:
        raise ConfigError(field, value, "must be a list of numbers")
    if size is not None and arr.size != size:
        raise ConfigError(field, value, f"must have {size} entries, has {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, value, "must be finite")
    if positive_only and np.any(arr <= 0.0):
        raise ConfigError(field, value, "every entry must be > 0")
    if minimum is not None and np.any(arr < minimum):
        raise ConfigError(field, value, f"every entry must be >= {minimum:g}")
    return arr


def readonly_view(arr: np.ndarray) -> np.ndarray:
    """A read-only view of ``arr``: callers see every update, and cannot write through it."""
    view = arr.view()
    view.flags.writeable = False
    return view


def frozen_array(arr: np.ndarray) -> np.ndarray:
    """Make an array read-only, so a frozen dataclass stays frozen."""
    arr = np.array(arr, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


def table_keys(where: str, table: Mapping[str, Any], allowed: Sequence[str],
               required: Sequence[str] = ()) -> None:
    """A table of a file holds only ``allowed`` keys and every ``required`` one; errors name
    ``where.key``."""
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}.{key}", table[key], f"unknown key; allowed: {', '.join(allowed)}")
    for key in required:
        if key not in table:
            raise ConfigError(f"{where}.{key}", None, "is required")


def names(field: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ConfigError(field, value, "must be a list of names")
    for item in value:
        if not isinstance(item, str):
            raise ConfigError(field, value, "must be a list of names")
    return tuple(value)
