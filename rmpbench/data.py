"""Where the packaged data folders (scenarios/, solvers/) are found.

In a wheel they are installed as rmpbench/_data/<name>; in a source checkout (or an
editable install) the top-level folders of the repository are used. The repository's
top-level folders are the one source of truth; the wheel carries copies of them.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """The folder holding the packaged ``name`` files ("scenarios" or "solvers")."""
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"{name}: packaged data folder not found next to {_PACKAGE}")


def read_toml(path: str | Path) -> dict:
    """Parse the TOML file at ``path``; a ValueError names the file and what is wrong with it
    (not UTF-8 text, or not valid TOML)."""
    path = Path(path)
    data = path.read_bytes()
    return parse_toml(data, str(path))


def parse_toml(data: bytes, where: str) -> dict:
    """Parse TOML ``data`` read from ``where``; a ValueError names ``where`` on any error."""
    import tomllib

    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{where}: not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x}); "
            "a TOML file must be UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: not valid TOML ({exc})") from None
