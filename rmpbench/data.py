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
