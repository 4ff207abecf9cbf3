"""One root for every error raised at set-up time.

Errors in the control loop are never raised: a cycle returns a status instead (see
``leadthrough.controller``). Everything raised while building models, reading files or
validating configuration derives from :class:`LeadThroughError`, so a caller (the CLI) can
catch one class and print one line.
"""

from __future__ import annotations

import os

from typing import Any, Iterable


class LeadThroughError(Exception):
    """Root of every error this package raises."""


class ConfigError(LeadThroughError, ValueError):
    """A configuration value is missing, of the wrong type or out of range.

    The message names the field, the offending value and what is allowed.
    """

    def __init__(self, field: str, value: Any, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {_short(value)}: {allowed}")


class RobotModelError(LeadThroughError):
    """A robot could not be built: unknown name, missing file or frame, bad URDF."""


class DataError(LeadThroughError, ValueError):
    """A data file (logged CSV, program, recorded QPs) is malformed."""


def choices_text(choices: Iterable[Any]) -> str:
    """Render valid choices for an error message: ``"a", "b" or "c"``."""
    items = [repr(c) if isinstance(c, str) else str(c) for c in choices]
    if not items:
        return "(none)"
    if len(items) == 1:
        return items[0]
    return ", ".join(items[:-1]) + " or " + items[-1]


def _short(value: Any, limit: int = 80) -> str:
    if hasattr(value, "tolist"):  # numpy arrays and scalars read like the TOML they came from
        value = value.tolist()
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    text = repr(value)
    if len(text) <= limit:
        return text
    if isinstance(value, str) and os.sep in value:  # a path: its end names the file
        return text[0] + "..." + text[len(text) - limit + 4:]
    return text[: limit - 3] + "..."
