"""The OSQP C library as a pinned library: the shared object of the ``osqp`` wheel
(``osqp/ext_builtin*.so``), its version gate (the package's and the C library's own
osqp_version()), its symbols and the ctypes prototypes of the functions called from Python
(setup, checks, teardown), loaded once."""

from __future__ import annotations

import ctypes

from rmpbench.backends.c_library import CVersion, Library, PinnedLibrary
from rmpbench.backends.osqp_compiled.layout import EXTENSION, NAME, SUPPORTED_VERSIONS, SYMBOLS

#: The prototypes of the functions called through ctypes whose return value is read.
PROTOTYPES = {
    "osqp_version": (None, ctypes.c_char_p),
    "osqp_error_message": ([ctypes.c_int], ctypes.c_char_p),
    "osqp_setup": (None, ctypes.c_int),
    "osqp_cleanup": (None, ctypes.c_int),
    "osqp_solve": (None, ctypes.c_int),
}

#: The osqp wheel's C library, pinned to its package version and C library version.
LIBRARY = PinnedLibrary(
    NAME,
    "osqp",
    EXTENSION,
    SUPPORTED_VERSIONS,
    SYMBOLS,
    PROTOTYPES,
    c_version=CVersion("OSQP C library", "osqp_version", SUPPORTED_VERSIONS),
)


def error_message(lib: Library, code: int) -> str:
    """OSQP's message for an error code ≥ 1 (osqp_error_message clamps codes past the last)."""
    if code < 1:
        return f"error {code}"
    return f"{lib.cdll.osqp_error_message(int(code)).decode()} (error {code})"
