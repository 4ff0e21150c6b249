"""Where the packaged data folders (scenarios/, solvers/) are found.

In a wheel they are installed as rmpbench/_data/<name>; in a source checkout (or an
editable install) the top-level folders of the repository are used. The repository's
top-level folders are the one source of truth; the wheel carries copies of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rmpbench.errors import ConfigError

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """The folder holding the packaged ``name`` files ("scenarios" or "solvers")."""
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"{name}: packaged data folder not found next to {_PACKAGE}")


def read_toml(path: str | Path) -> dict:
    """Parse the TOML file at ``path``; a :class:`ConfigError` (a ValueError) names the file
    and what is wrong with it (not UTF-8 text, or not valid TOML)."""
    path = Path(path)
    data = path.read_bytes()
    return parse_toml(data, str(path))


def parse_toml(data: bytes, where: str) -> dict:
    """Parse TOML ``data`` read from ``where``; a :class:`ConfigError` names ``where`` on any
    error."""
    import tomllib

    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{where}: not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x}); "
            "a TOML file must be UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML ({exc})") from None


# ------------------------------------------------------------------ checking what is read


@dataclass(frozen=True)
class Key:
    """What one key of a TOML table admits.

    Attributes:
        kind: int, float (an integer is taken too), str, bool or list.
        low, high: the range of a number (of each item of a list of numbers), or None.
        open_low: True when the value must exceed ``low`` (e.g. a tolerance > 0).
        item: the kind of a list's items (int, float or str).
        choices: the valid strings (of a str, or of each item of a list of str): a callable
            returning them, so that a folder's contents are read only when checked.
        unit: shown after the range ("s", "rad/s").
    """

    kind: type
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    item: type | None = None
    choices: Callable[[], Iterable[str]] | None = None
    unit: str = ""

    def words(self) -> str:
        """What the key admits, in words ("a number > 0 [s]", "one of paper, high")."""
        kind = self.item if self.kind is list else self.kind
        base = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
        text = base.get(kind, kind.__name__)
        if self.choices is not None:
            text = "one of " + ", ".join(sorted(self.choices()))
        elif self.low is not None and self.high is not None:
            text += f" in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"
        elif self.low is not None:
            text += f" {'>' if self.open_low else '≥'} {self.low:g}"
        if self.unit:
            text += f" [{self.unit}]"
        return f"a list, each item {text}" if self.kind is list else text

    def problem(self, value: Any, kind: type | None = None) -> str | None:
        """Why ``value`` is not admitted as one ``kind`` (default: the key's), or None."""
        kind = kind or self.kind
        if kind is list:
            if not isinstance(value, list):
                return "not a list"
            return next((p for p in map(lambda v: self.problem(v, self.item), value) if p), None)
        if kind is bool or isinstance(value, bool):
            ok = kind is bool and isinstance(value, bool)
            return None if ok else f"{value!r} is not {Key(kind).words()}"
        if kind is str:
            if not isinstance(value, str):
                return f"{value!r} is not a string"
            names = None if self.choices is None else set(self.choices())
            return None if names is None or value in names else f"{value!r} is unknown"
        if not isinstance(value, int if kind is int else int | float):
            return f"{value!r} is not {'an integer' if kind is int else 'a number'}"
        if not math.isfinite(value):
            return f"{value!r} is not finite"
        below = self.low is not None and (value <= self.low if self.open_low else value < self.low)
        above = self.high is not None and value > self.high
        return f"{value!r} is out of range" if below or above else None


def check_table(
    where: str, table: str, raw: Any, keys: dict[str, Key], required: Iterable[str] = ()
) -> dict[str, Any]:
    """``raw`` (the TOML table ``[table]`` of the file ``where``) with every value checked
    against ``keys`` (floats as float, lists as lists).

    Raises:
        ConfigError: not a table, an unknown or a missing key, or a value not admitted; the
            message names the file, the table, the key, the value and what is valid.
    """
    check_keys(where, table, raw, keys)
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{where}: [{table}] is missing key(s) {', '.join(missing)}")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        spec = keys[key]
        why = spec.problem(value)
        if why is not None:
            hint = (
                f" (write {key} = [{value!r}])"
                if spec.kind is list and isinstance(value, str)
                else ""
            )
            raise ConfigError(
                f"{where}: [{table}] {key} = {value!r}: {why}; it must be {spec.words()}{hint}"
            )
        out[key] = _converted(spec, value)
    return out


def check_keys(where: str, table: str, raw: Any, allowed: Iterable[str]) -> None:
    """Refuse a ``raw`` ``[table]`` of the file ``where`` that is not a table, or that has a
    key other than ``allowed`` (a misspelt one); the message names the file, the table, the
    unknown keys and the valid ones."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: [{table}] must be a table, got {raw!r}")
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ConfigError(
            f"{where}: [{table}] has unknown key(s) {', '.join(unknown)}; valid keys: "
            f"{', '.join(allowed)}"
        )


def _converted(spec: Key, value: Any) -> Any:
    if spec.kind is list:
        return [float(v) for v in value] if spec.item is float else list(value)
    return float(value) if spec.kind is float else value


def check_tables(where: str, raw: dict, allowed: Iterable[str]) -> None:
    """Refuse a table of the file ``where`` other than ``allowed`` (a misspelt one)."""
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ConfigError(
            f"{where}: unknown table(s) {', '.join(unknown)}; valid tables: {', '.join(allowed)}"
        )
