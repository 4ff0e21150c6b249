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
- holds ``__``, for every name but a scenario's (docs/running.md lets a scenario file be named
  ``p__q.toml``).

A key does not rest on these rules: each of its names is written with :func:`key_part`, an
injective encoding whose output never holds ``__`` or ``=`` and never starts or ends with
``_``, so the parts of a key are found again by splitting it at ``__``, and a name's part
(no ``=``) is never taken for a grid point's ``NAME=value``. No two cases share a key,
whatever names were accepted.
"""

from __future__ import annotations

import unicodedata

from rmpbench.errors import RmpbenchError

#: The separator of a case key's parts.
KEY_SEPARATOR = "__"
#: The longest name, in bytes of UTF-8 as written in a key (:func:`key_part`; a case key
#: joins a scenario's and a solver's).
MAX_NAME_BYTES = 80
#: The version of the case keys' format, in every run's settings fingerprint: a folder
#: written with other keys is refused by ``--resume`` rather than half redone. 2: every name
#: written with :func:`key_part` (1: names as they were, a scenario's ``%`` and ``=``
#: escaped).
KEY_FORMAT = 2
#: Characters :func:`key_part` always escapes: the escape itself and the point's "=".
_ESCAPED = frozenset("%=")


def key_part(name: str) -> str:
    """``name`` as a part of a case key (and so of file names): ``%``, ``=`` and every ``_``
    that starts or ends the name or touches another ``_`` written ``%XX`` (hex of its code
    point), so the part holds no ``__`` and no ``=``, and does not start or end with ``_``.
    Injective: ``urllib.parse.unquote`` gives ``name`` back; "" is written "%" (no other
    name's part is "%").
    """
    if not name:
        return "%"
    last = len(name) - 1
    out = []
    for i, ch in enumerate(name):
        edge = ch == "_" and (i in (0, last) or name[i - 1] == "_" or name[i + 1] == "_")
        out.append(f"%{ord(ch):02X}" if ch in _ESCAPED or edge else ch)
    return "".join(out)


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
    size = len(key_part(name).encode("utf-8"))
    if size > MAX_NAME_BYTES:
        return (
            f"it is {size} bytes long as part of a case key (UTF-8; '%', '=' and a '_' at an "
            f"end or beside another count 3), more than {MAX_NAME_BYTES}"
        )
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


__all__ = [
    "KEY_FORMAT",
    "KEY_SEPARATOR",
    "MAX_NAME_BYTES",
    "NameRefused",
    "check_name",
    "check_scenario_name",
    "key_part",
]
