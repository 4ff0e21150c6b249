"""The loaded OSQP C library: the shared object of the ``osqp`` wheel, its symbol addresses
(for the compiled kernel) and a ctypes handle (for setup, checks and teardown in Python)."""

from __future__ import annotations

import ctypes
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from rmpbench.backends.c_library import extension_library, load_cdll, symbol_addresses
from rmpbench.backends.osqp_compiled.layout import EXTENSION, NAME, SUPPORTED_VERSIONS
from rmpbench.compiled.solver import Unavailable

#: The prototypes of the functions called through ctypes whose return value is read.
PROTOTYPES = {
    "osqp_version": (None, ctypes.c_char_p),
    "osqp_error_message": ([ctypes.c_int], ctypes.c_char_p),
    "osqp_setup": (None, ctypes.c_int),
    "osqp_cleanup": (None, ctypes.c_int),
    "osqp_solve": (None, ctypes.c_int),
}


@dataclass(frozen=True)
class Library:
    """The loaded C library: its path, symbol addresses and a ctypes handle (Python only)."""

    path: Path
    package_version: str
    c_version: str
    address: dict[str, int]
    cdll: ctypes.CDLL


def open_library(version: str, symbols: Iterable[str]) -> Library:
    """The C library of the installed osqp ``version`` with the addresses of ``symbols``
    (no layout checks).

    Raises:
        Unavailable: the version is not pinned, the extension module cannot be loaded, a
            symbol is missing, or the C library's osqp_version() is not the pinned one.
    """
    if version not in SUPPORTED_VERSIONS:
        raise Unavailable(
            f"{NAME}: osqp {version} is installed; the struct layouts are pinned to osqp "
            f"{', '.join(SUPPORTED_VERSIONS)}"
        )
    try:
        path = extension_library(EXTENSION)
    except (ImportError, OSError) as exc:
        raise Unavailable(f"{NAME}: cannot load {EXTENSION}: {exc}") from None
    try:
        address = symbol_addresses(path, symbols)
    except Unavailable as exc:
        raise Unavailable(f"{NAME}: {exc}") from None
    cdll = load_cdll(path, PROTOTYPES)
    c_version = cdll.osqp_version().decode()
    expected = SUPPORTED_VERSIONS[version]
    if c_version != expected:
        raise Unavailable(
            f"{NAME}: osqp {version} carries OSQP C library {c_version}, expected {expected}"
        )
    return Library(path, version, c_version, address, cdll)


def error_message(lib: Library, code: int) -> str:
    """OSQP's message for an error code ≥ 1 (osqp_error_message clamps codes past the last)."""
    if code < 1:
        return f"error {code}"
    return f"{lib.cdll.osqp_error_message(int(code)).decode()} (error {code})"
