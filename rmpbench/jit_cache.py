"""numba's cache keyed by rmpbench's sources, so that it never serves stale machine code.

numba checks a cached function against its own file's time stamp only: a kernel that
inlines a helper of another file (``inline="always"``) is served from the cache after that
helper was edited. So the cache folder is keyed by a digest of every source file of the
package: ``$NUMBA_CACHE_DIR/rmpbench-<digest>`` (``NUMBA_CACHE_DIR`` defaults to
``$XDG_CACHE_HOME/rmpbench/numba``, i.e. ``~/.cache/rmpbench/numba``). Any edit gives a new,
empty folder; the same sources, in any process, find the same one. :func:`key_numba_cache`
runs when rmpbench is imported, before numba compiles anything of it.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
#: The prefix of a keyed cache folder's name.
PREFIX = "rmpbench-"


def sources_digest(package: Path = _PACKAGE) -> str:
    """A digest of the package's Python sources (their paths and bytes), 16 hex digits."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def keyed_cache_dir(base: str | os.PathLike, digest: str) -> Path:
    """The cache folder for sources of ``digest`` under ``base`` (``base`` itself when it is
    that folder already: a child process handed its parent's keyed folder)."""
    base = Path(base)
    return base if base.name == PREFIX + digest else base / (PREFIX + digest)


def _default_base() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "rmpbench" / "numba"


def key_numba_cache() -> Path:
    """Point numba's cache at the folder of these sources (the environment, for processes
    started from this one, and numba's config if numba is imported already); the folder."""
    base = os.environ.get("NUMBA_CACHE_DIR") or _default_base()
    folder = keyed_cache_dir(base, sources_digest())
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before rmpbench: its config has read the environment
        numba.config.CACHE_DIR = str(folder)
    return folder
