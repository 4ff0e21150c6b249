"""The [robot] table of a scenario that names a URDF, and how the URDF travels with it.

A scenario file names its URDF by a path relative to itself. :func:`attach_urdf` appends the
URDF's text to the scenario's bytes as a table ``[attached_urdf]`` (``path``, ``text``), and
:func:`robot_from_urdf` reads the attached text when there is one: a worker sent the bytes
builds the robot without the file.
"""

from __future__ import annotations

import json
from pathlib import Path

from rmpbench.data import parse_toml
from rmpbench.errors import ConfigError
from rmpbench.robots.chain import Robot
from rmpbench.robots.urdf import urdf_robot

#: The table a scenario's URDF text travels in.
ATTACHED = "attached_urdf"
_LIMIT_KEYS = ("q0", "q_min", "q_max", "qd_min", "qd_max")


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string (JSON's escapes are TOML's; DEL is escaped too)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _read(where: str, path: str) -> str:
    """The text of the URDF ``path`` (relative to the scenario file ``where``)."""
    file = Path(where).parent / path
    try:
        return file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(
            f"{where}: [robot] urdf = {path!r}: cannot read {file}: {reason}"
        ) from None


def attach_urdf(data: bytes, where: str) -> bytes:
    """The scenario's bytes with the text of the URDF its [robot] table names appended as
    ``[attached_urdf]`` (unchanged for a catalogue robot, a scenario that carries its URDF
    already, or a document that does not parse: loading it reports that).

    Raises:
        ConfigError: the URDF file cannot be read (naming the scenario, the key, the path).
    """
    try:
        raw = parse_toml(data, where)
    except ValueError:
        return data
    rob = raw.get("robot")
    if not isinstance(rob, dict) or not isinstance(rob.get("urdf"), str) or ATTACHED in raw:
        return data
    text = _read(where, rob["urdf"])
    head = b"" if data.endswith(b"\n") or not data else b"\n"
    table = f"\n[{ATTACHED}]\npath = {_toml_string(rob['urdf'])}\ntext = {_toml_string(text)}\n"
    return data + head + table.encode("utf-8")


def _urdf_text(where: str, raw: dict, path: str) -> str:
    """The URDF text a scenario names: attached to it, else read beside the file."""
    attached = raw.get(ATTACHED)
    if attached is not None:
        if not isinstance(attached, dict) or not isinstance(attached.get("text"), str):
            raise ConfigError(f"{where}: [{ATTACHED}] must be a table with a string 'text'")
        if attached.get("path") != path:
            raise ConfigError(
                f"{where}: [{ATTACHED}] path = {attached.get('path')!r} is not the "
                f"[robot] urdf = {path!r}"
            )
        return attached["text"]
    return _read(where, path)


def robot_from_urdf(where: str, raw: dict, rob: dict) -> Robot:
    """The robot of a [robot] table that names a URDF (``raw``: the whole document, for
    its attached text; ``where``: the scenario file, for messages)."""
    for key in ("urdf", "base", "tip"):
        if not isinstance(rob.get(key), str) or not rob[key]:
            raise ConfigError(f"{where}: [robot] {key} must be a non-empty string")
    text = _urdf_text(where, raw, rob["urdf"])
    label = f"{where}: [robot] urdf = {rob['urdf']!r}"
    limits = {k: rob[k] for k in _LIMIT_KEYS if k in rob}
    try:
        return urdf_robot(
            text,
            label,
            rob["base"],
            rob["tip"],
            tip_xyz=rob.get("tip_xyz", (0.0, 0.0, 0.0)),
            name=str(rob["name"]) if "name" in rob else None,
            **limits,
        )
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(label) else f"{label}: {msg}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{label}: {exc}") from None
