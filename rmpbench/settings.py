"""Solver settings checked before any solve: unknown names and invalid values are errors.

A solver declares what it takes as ``{name: SettingSpec}``. :func:`check_settings` raises a
:class:`rmpbench.errors.ConfigError` (a ValueError) that names the setting and the solver,
and lists the valid names, so that a misspelt or meaningless setting never runs silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rmpbench.errors import ConfigError


@dataclass(frozen=True)
class SettingSpec:
    """One setting: its type and the values it admits.

    Attributes:
        kind: float, int, bool, str, or object (anything, unchecked).
        minimum: the smallest admitted value (numbers), or None.
        strict: True when the value must exceed ``minimum`` (e.g. a tolerance > 0).
        doc: one line for error messages and `rmpbench list solvers`.
    """

    kind: type
    minimum: float | None = None
    strict: bool = False
    doc: str = ""

    def check(self, solver: str, name: str, value: Any) -> Any:
        """The value converted to ``kind``; ConfigError when it is not admitted."""
        where = f"{solver}: setting {name!r}"
        if self.kind is object:
            return value
        if self.kind is bool:
            if not isinstance(value, bool | int) or value not in (0, 1):
                raise ConfigError(f"{where} must be true or false, got {value!r}")
            return bool(value)
        if self.kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{where} must be a string, got {value!r}")
            return value
        if isinstance(value, bool) and self.kind is int:
            value = int(value)  # a C int flag (OSQP's polishing) given as true/false
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if self.kind is int and float(value) != int(value):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        if self.minimum is not None:
            low = self.minimum
            if (self.strict and not value > low) or (not self.strict and not value >= low):
                bound = f"> {low:g}" if self.strict else f"≥ {low:g}"
                raise ConfigError(f"{where} must be {bound}, got {value!r}")
        return self.kind(value)


#: Shorthands for the common kinds.
POSITIVE = SettingSpec(float, 0.0, strict=True)
NONNEGATIVE = SettingSpec(float, 0.0)
COUNT = SettingSpec(int, 1)
FLAG = SettingSpec(bool)


def check_settings(
    solver: str, spec: dict[str, SettingSpec], settings: dict[str, Any]
) -> dict[str, Any]:
    """``settings`` with every value checked against ``spec`` (converted to its kind).

    Raises:
        ConfigError: (a ValueError) an unknown setting (listing the valid ones) or an invalid value.
    """
    unknown = sorted(set(settings) - set(spec))
    if unknown:
        valid = ", ".join(sorted(spec)) or "none"
        raise ConfigError(
            f"{solver}: unknown setting(s) {', '.join(map(repr, unknown))}; valid settings: {valid}"
        )
    return {k: spec[k].check(solver, k, v) for k, v in settings.items()}
