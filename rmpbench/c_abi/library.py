"""A solver library of the C ABI: found, loaded once per process, its symbols and ABI
version checked (see ``rmpbench_solver.h``).

:func:`open_library` gives a :class:`CLibrary` or raises
:class:`~rmpbench.compiled.solver.Unavailable` saying why not: the file does not exist (on
this host: a C solver's library must be at the same path on every worker of a cluster), the
dynamic loader refuses it, a symbol is missing, or its ABI version is another one.
"""

from __future__ import annotations

import ctypes
import re
import socket
from dataclasses import dataclass
from pathlib import Path

from rmpbench.backends.c_library import Struct, load_cdll, struct, symbol_addresses
from rmpbench.c_abi.abi import ABI_VERSION
from rmpbench.compiled.solver import Unavailable

#: The status codes of the header (enum rmpbench_status).
CODES: dict[str, int] = {
    "RMPBENCH_SOLVED": 0,
    "RMPBENCH_MAX_ITER": 1,
    "RMPBENCH_INFEASIBLE": 2,
    "RMPBENCH_SINGULAR": 3,
    "RMPBENCH_FAILED": 4,
    "RMPBENCH_INACCURATE": 5,
    "RMPBENCH_UNSUPPORTED": 7,
}

#: struct rmpbench_info (24 bytes).
INFO: Struct = struct(
    "rmpbench_info",
    (("iterations", "int"), ("code", "int"), ("solve_time", "double"), ("residual", "double")),
)
_VP = ctypes.c_void_p
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class CLibrary:
    """A loaded solver library: its path, prefix, the name it exports (PREFIX_name, else
    the prefix), the address of PREFIX_solve (for compiled code) and a ctypes handle
    (setup and free from Python)."""

    path: Path
    prefix: str
    name: str
    solve: int
    cdll: ctypes.CDLL

    def setup(self, n: int, m: int, settings: ctypes.Array, count: int) -> int:
        """PREFIX_setup(n, m, settings, count): the workspace's address (0 for NULL)."""
        return int(getattr(self.cdll, f"{self.prefix}_setup")(n, m, settings, count) or 0)

    def free_address(self) -> int:
        """The address of PREFIX_free."""
        return int(ctypes.cast(getattr(self.cdll, f"{self.prefix}_free"), _VP).value)


def check_prefix(prefix: str) -> str:
    """``prefix`` when it is a C identifier; ValueError otherwise."""
    if not isinstance(prefix, str) or not _IDENTIFIER.match(prefix):
        raise ValueError(f"prefix: {prefix!r} is not a C identifier (letters, digits, _)")
    return prefix


def default_prefix(path: str | Path) -> str:
    """The prefix of a library named like ``libPREFIX.so`` (the file's stem without "lib")."""
    stem = Path(path).name.split(".", 1)[0]
    return stem.removeprefix("lib") or stem


def symbols(prefix: str) -> tuple[str, ...]:
    """The symbols a library of ``prefix`` must export."""
    return tuple(f"{prefix}_{part}" for part in ("setup", "solve", "free", "abi_version"))


def open_library(path: str | Path, prefix: str) -> CLibrary:
    """The library at ``path`` speaking the ABI with ``prefix``.

    Raises:
        Unavailable: no such file on this host, the loader refuses it, a symbol of
            :func:`symbols` is missing, or its PREFIX_abi_version is not :data:`ABI_VERSION`.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise Unavailable(
            f"{path} does not exist on host {socket.gethostname()} (a C solver's library "
            "must be at the same path on every machine that runs its cases)"
        )
    try:
        address = symbol_addresses(path, symbols(prefix))
    except Unavailable as exc:
        raise Unavailable(f"{path}: {exc}") from None
    prototypes = {
        f"{prefix}_setup": ([ctypes.c_int, ctypes.c_int, _VP, ctypes.c_int], _VP),
        f"{prefix}_free": ([_VP], None),
    }
    cdll = load_cdll(path.resolve(), prototypes)
    version = ctypes.c_int.from_address(address[f"{prefix}_abi_version"]).value
    if version != ABI_VERSION:
        raise Unavailable(
            f"{path}: {prefix}_abi_version is {version}; this rmpbench speaks the C ABI "
            f"version {ABI_VERSION} (rebuild the library against `rmpbench list abi`)"
        )
    name = _exported_name(cdll, prefix)
    return CLibrary(path.resolve(), prefix, name, address[f"{prefix}_solve"], cdll)


def _exported_name(cdll: ctypes.CDLL, prefix: str) -> str:
    """PREFIX_name (a C string), else the prefix."""
    try:
        name = ctypes.c_char.in_dll(cdll, f"{prefix}_name")
    except ValueError:
        return prefix
    return ctypes.string_at(ctypes.addressof(name)).decode(errors="replace") or prefix
