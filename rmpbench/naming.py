"""The one rule for names that become parts of file names: solvers, scenarios, parameters.

A run stores each case as ``cases/KEY.json`` and its arrays as ``steps/*.npz``, with keys
such as ``track__SCENARIO__SOLVER__TIER__rN``, ``xval__SCENARIO__SOLVER`` and
``stream__SCENARIO``. A name is therefore refused, with a :class:`NameRefused` (a
ValueError) that says what it names and why, when it

- is not a string, is empty, or is only whitespace, or starts or ends with whitespace;
- holds a control character (a newline, a NUL, an escape, …);
- holds a path separator ``/`` or ``\\``, or ``..``, or starts with ``.`` (a hidden file);
- is longer than :data:`MAX_NAME_BYTES` bytes in UTF-8 (a key joins several names, and a
  file name has at most 255 bytes);
- holds the key separator ``__``, for every name but a scenario's: the README lets a
  scenario file be named ``p__q.toml``. With no ``__`` in a solver's name, a key's parts
  are found again from the right, so no two cases can share a key.
"""

from __future__ import annotations

import unicodedata

from rmpbench.errors import RmpbenchError

#: The separator of a case key's parts.
KEY_SEPARATOR = "__"
#: The longest name, in bytes of UTF-8 (a case key joins a scenario's and a solver's).
MAX_NAME_BYTES = 80


class NameRefused(RmpbenchError, ValueError):
    """A name that cannot be part of a file name or a case key."""


def _problem(name: str, *, separator_allowed: bool) -> str | None:
    """Why ``name`` is refused, or None when it is fine."""
    if not name:
        return "it is empty"
    if not name.strip():
        return "it is only whitespace"
    if name != name.strip():
        return "it starts or ends with whitespace"
    bad = next((ch for ch in name if unicodedata.category(ch).startswith("C")), None)
    if bad is not None:
        return f"it holds the control character {bad!r}"
    for part in ("/", "\\"):
        if part in name:
            return f"it holds the path separator {part!r}"
    if ".." in name:
        return "it holds '..'"
    if name.startswith("."):
        return "it starts with '.'"
    if not separator_allowed and KEY_SEPARATOR in name:
        return f"it holds {KEY_SEPARATOR!r}, the separator of the parts of a case key"
    size = len(name.encode("utf-8"))
    if size > MAX_NAME_BYTES:
        return f"it is {size} bytes long in UTF-8, more than {MAX_NAME_BYTES}"
    return None


def check_name(what: str, name: object, *, separator_allowed: bool = False) -> str:
    """``name`` unchanged when it can be part of a file name and a case key (see the module
    docstring); ``what`` says what it names in the error ("solver", "scenario",
    "grid parameter"). ``separator_allowed`` admits ``__`` (scenario names).

    Raises:
        NameRefused: (a ValueError) naming ``what``, the name and why it is refused.
    """
    if not isinstance(name, str):
        raise NameRefused(f"{what}: a name must be a string, got {type(name).__name__}")
    why = _problem(name, separator_allowed=separator_allowed)
    if why is not None:
        raise NameRefused(f"{what}: the name {name!r} cannot be used: {why}")
    return name


def check_scenario_name(name: object) -> str:
    """:func:`check_name` for a scenario (``__`` allowed)."""
    return check_name("scenario", name, separator_allowed=True)


__all__ = ["KEY_SEPARATOR", "MAX_NAME_BYTES", "NameRefused", "check_name", "check_scenario_name"]
