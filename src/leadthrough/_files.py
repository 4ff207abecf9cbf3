"""Reading and writing the package's files: TOML inputs with one clear error, JSON outputs."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np

from .errors import DataError


def _existing(path: str | Path, what: str, error: type[Exception]) -> Path:
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} file {str(path)!r} does not exist")
    return path


def read_text(path: str | Path, what: str, error: type[Exception] = DataError) -> str:
    """The UTF-8 text of the ``what`` file (e.g. ``"program"``) at ``path``; one ``error``
    naming the file when it is missing or not text."""
    path = _existing(path, what, error)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} file {str(path)!r} is not UTF-8 text: {exc}") from None


def read_toml(path: str | Path, what: str, error: type[Exception] = DataError) -> dict:
    """The parsed ``what`` TOML file at ``path``; one ``error`` naming the file when it is
    missing or not valid (UTF-8) TOML."""
    path = _existing(path, what, error)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{what} file {str(path)!r} is not valid TOML: {exc}") from None


def json_safe(value):
    """``value`` with numpy scalars made Python, NaN/inf made None (JSON has neither) and
    dataclass instances made dicts, recursively through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: json_safe(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value
