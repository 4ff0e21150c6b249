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
import struct as _struct
from dataclasses import dataclass, field
from pathlib import Path

from rmpbench.backends.c_library import Struct, load_cdll, struct, symbol_addresses
from rmpbench.c_abi.abi import ABI_VERSION
from rmpbench.compiled.solver import Unavailable
from rmpbench.errors import ConfigError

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
#: The most entries rmpbench reads from PREFIX_settings before it wants its NULL name.
MAX_SETTINGS = 64


class LibraryRefused(Unavailable):
    """A C-ABI library that cannot be registered; the message names the file and why."""


class _Setting(ctypes.Structure):
    """struct rmpbench_setting: a name (const char *) and a default (double)."""

    _fields_ = (("name", ctypes.c_char_p), ("value", ctypes.c_double))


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
    settings: dict[str, float] = field(default_factory=dict)

    def setup(self, n: int, m: int, settings: ctypes.Array, count: int) -> int:
        """PREFIX_setup(n, m, settings, count): the workspace's address (0 for NULL)."""
        return int(getattr(self.cdll, f"{self.prefix}_setup")(n, m, settings, count) or 0)

    def free_address(self) -> int:
        """The address of PREFIX_free."""
        return int(ctypes.cast(getattr(self.cdll, f"{self.prefix}_free"), _VP).value)


def check_prefix(prefix: str) -> str:
    """``prefix`` when it is a C identifier; ValueError otherwise."""
    if not isinstance(prefix, str) or not _IDENTIFIER.match(prefix):
        raise ConfigError(f"prefix: {prefix!r} is not a C identifier (letters, digits, _)")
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
        LibraryRefused: no such file on this host, the loader refuses it, a symbol of
            :func:`symbols` is missing (the message lists the library's ``*_setup``
            symbols), its PREFIX_abi_version is not :data:`ABI_VERSION`, or its
            PREFIX_settings is malformed.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise LibraryRefused(
            f"{path} does not exist on host {socket.gethostname()} (a C solver's library "
            "must be at the same path on every machine that runs its cases)"
        )
    try:
        address = symbol_addresses(path, symbols(prefix))
    except Unavailable as exc:
        raise LibraryRefused(f"{path}: {exc}{_prefix_hint(path, prefix)}") from None
    prototypes = {
        f"{prefix}_setup": ([ctypes.c_int, ctypes.c_int, _VP, ctypes.c_int], _VP),
        f"{prefix}_free": ([_VP], None),
    }
    cdll = load_cdll(path.resolve(), prototypes)
    version = ctypes.c_int.from_address(address[f"{prefix}_abi_version"]).value
    if version != ABI_VERSION:
        raise LibraryRefused(
            f"{path}: {prefix}_abi_version is {version}; this rmpbench speaks the C ABI "
            f"version {ABI_VERSION} (rebuild the library against `rmpbench list abi`)"
        )
    name = _exported_name(cdll, prefix)
    settings = exported_settings(cdll, prefix, path)
    return CLibrary(path.resolve(), prefix, name, address[f"{prefix}_solve"], cdll, settings)


def exported_settings(cdll: ctypes.CDLL, prefix: str, path: Path) -> dict[str, float]:
    """name → default of PREFIX_settings (an array of struct rmpbench_setting ending with a
    NULL name), in its order; {} when the library does not export it.

    Raises:
        LibraryRefused: a name that is not a C identifier or comes twice, a default that is
            not finite, or no NULL name within :data:`MAX_SETTINGS` entries.
    """
    try:
        first = _Setting.in_dll(cdll, f"{prefix}_settings")
    except ValueError:
        return {}
    entries = (_Setting * (MAX_SETTINGS + 1)).from_address(ctypes.addressof(first))
    out: dict[str, float] = {}
    for j, entry in enumerate(entries):
        if entry.name is None:
            return out
        name = entry.name.decode(errors="replace")
        where = f"{path}: {prefix}_settings[{j}]"
        if not _IDENTIFIER.match(name) or name in out:
            why = "comes twice" if name in out else "is not a C identifier"
            raise LibraryRefused(f"{where}: the name {name!r} {why}")
        if not (entry.value - entry.value == 0.0):
            raise LibraryRefused(f"{where} ({name}): the default {entry.value!r} is not finite")
        out[name] = float(entry.value)
    raise LibraryRefused(
        f"{path}: {prefix}_settings has no entry with a NULL name within its first "
        f"{MAX_SETTINGS} (the list must end with {{NULL, 0}})"
    )


def _prefix_hint(path: Path, prefix: str) -> str:
    """What the library exports instead, for a message about a missing symbol."""
    setups = exported_setups(path)
    if setups is None or f"{prefix}_setup" in setups:
        return ""
    if not setups:
        return f"; it exports no *_setup symbol at all (is {path.name} a C-ABI library?)"
    prefixes = ", ".join(s.removesuffix("_setup") for s in setups)
    return (
        f"; it exports {', '.join(setups)}: a wrong prefix? (name it as c:PATH:PREFIX, with "
        f"PREFIX one of {prefixes})"
    )


def exported_setups(path: Path) -> list[str] | None:
    """The defined global symbols ending in ``_setup`` in the dynamic symbol table of the
    ELF shared object ``path`` (64-bit, little-endian), sorted; None where it cannot be
    read (another format)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return None
    try:
        return sorted(n for n in _dynamic_symbols(data) if n.endswith("_setup"))
    except _struct.error:
        return None


def _dynamic_symbols(data: bytes) -> list[str]:
    """The names of the defined global or weak symbols of .dynsym (ELF64, little-endian)."""
    (shoff,) = _struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = _struct.unpack_from("<HH", data, 0x3A)
    sections = [
        _struct.unpack_from("<IIQQQQIIQQ", data, shoff + j * shentsize) for j in range(shnum)
    ]
    names = []
    for sec in sections:
        if sec[1] != 11:  # SHT_DYNSYM
            continue
        strtab = sections[sec[6]]
        str_off, sym_off, count = strtab[4], sec[4], sec[5] // 24
        for j in range(count):
            st_name, st_info, _, st_shndx = _struct.unpack_from("<IBBH", data, sym_off + 24 * j)
            if st_shndx != 0 and (st_info >> 4) in (1, 2):  # defined, GLOBAL or WEAK
                end = data.index(b"\0", str_off + st_name)
                names.append(data[str_off + st_name : end].decode(errors="replace"))
    return names


def _exported_name(cdll: ctypes.CDLL, prefix: str) -> str:
    """PREFIX_name (a C string), else the prefix."""
    try:
        name = ctypes.c_char.in_dll(cdll, f"{prefix}_name")
    except ValueError:
        return prefix
    return ctypes.string_at(ctypes.addressof(name)).decode(errors="replace") or prefix
