"""What the compiled-tier adapters share about the C library of an installed wheel.

osqp-compiled, daqp-compiled and quadprog-compiled each call the shared object of a wheel's
extension module: through ctypes from Python (setup, checks, teardown) and at raw addresses
from compiled code (:mod:`rmpbench.compiled.ffi`). This module holds what they do alike: the
installed version and the shared object, symbol addresses and ctypes prototypes, fields of C
structs held in numpy byte buffers (offsets in bytes), a settings struct filled by the
library's own defaults function and the check of those defaults, C workspaces freed when the
Python object that owns them is collected, and the Unavailable of a failed check.
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.metadata
import weakref
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.compiled.ffi import module_library, symbol_address
from rmpbench.compiled.solver import Unavailable

#: A ctypes prototype: (argtypes, or None to leave them undeclared; restype).
Prototype = tuple[list | None, Any]


def installed_version(distribution: str) -> str | None:
    """The installed version of the distribution ``distribution``, None when it is not."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def extension_library(module: str) -> Path:
    """The shared object of the extension module ``module`` (ImportError, OSError: none)."""
    return module_library(importlib.import_module(module))


def symbol_addresses(path: Path, names: Iterable[str]) -> dict[str, int]:
    """name → address of each of ``names`` exported by the shared object ``path``.

    Raises:
        Unavailable: the library cannot be loaded, or it does not export one of ``names``.
    """
    address = {}
    for name in names:
        try:
            address[name] = symbol_address(path, name)
        except OSError as exc:
            raise Unavailable(f"{path.name} cannot be loaded: {exc}") from None
        except AttributeError:
            raise Unavailable(f"{path.name} does not export {name}") from None
    return address


def load_cdll(path: Path, prototypes: Mapping[str, Prototype]) -> ctypes.CDLL:
    """The shared object ``path`` through ctypes, with the prototypes (name → (argtypes,
    restype)) of the functions Python calls declared."""
    cdll = ctypes.CDLL(str(path))
    for name, (argtypes, restype) in prototypes.items():
        function = getattr(cdll, name)
        if argtypes is not None:
            function.argtypes = argtypes
        function.restype = restype
    return cdll


def require(reason: str | None, prefix: str = "") -> None:
    """Raise Unavailable(prefix + reason) when a check gave a reason (else do nothing)."""
    if reason is not None:
        raise Unavailable(f"{prefix}{reason}")


# -- C structs in numpy buffers ------------------------------------------------------------


def read_field(buf: np.ndarray, offset: int, dtype: Any) -> Any:
    """The value of C type ``dtype`` (a numpy dtype) at byte ``offset`` of the struct held
    in ``buf`` (an array of any dtype), as a Python int or float."""
    kind = np.dtype(dtype)
    return buf.view(np.uint8)[offset : offset + kind.itemsize].view(kind)[0].item()


def write_field(buf: np.ndarray, offset: int, dtype: Any, value: Any) -> None:
    """Write ``value`` as C type ``dtype`` at byte ``offset`` of the struct held in ``buf``."""
    kind = np.dtype(dtype)
    buf.view(np.uint8)[offset : offset + kind.itemsize].view(kind)[0] = value


def settings_buffer(
    size: int,
    fill_defaults: Callable[[ctypes.c_void_p], Any],
    write: Callable[[np.ndarray, str, Any], None],
    settings: Mapping[str, Any],
) -> np.ndarray:
    """A settings struct of ``size`` bytes: the library's defaults (``fill_defaults`` called
    with its address), then each of ``settings`` written by ``write(buf, name, value)``."""
    buf = np.zeros(size, dtype=np.uint8)
    fill_defaults(ctypes.c_void_p(buf.ctypes.data))
    for name, value in settings.items():
        write(buf, name, value)
    return buf


def check_defaults(
    fill_defaults: Callable[[ctypes.c_void_p], Any],
    size: int,
    read: Callable[[np.ndarray, str], Any],
    defaults: Mapping[str, Any],
    *,
    past: str,
    differs: Callable[[str, Any], str],
    rtol: float = 0.0,
) -> str | None:
    """None when ``fill_defaults`` writes ``defaults`` where ``read(buf, field)`` reads them
    (to a relative ``rtol``; 0: exactly) and nothing past ``size`` bytes (a guard of 64 bytes
    is watched); else ``past``, or ``differs(field, value read)`` for the first field off."""
    guard, sentinel = 64, 0xA5
    buf = np.full(size + guard, sentinel, dtype=np.uint8)
    fill_defaults(ctypes.c_void_p(buf.ctypes.data))
    if np.any(buf[size:] != sentinel):
        return past
    for field, expected in defaults.items():
        got = read(buf, field)
        if not np.isclose(got, expected, rtol=rtol, atol=0.0):
            return differs(field, got)
    return None


# -- C memory owned by Python objects ------------------------------------------------------


class Workspaces:
    """C workspaces owned by Python objects: each freed once, when its owner is collected
    (or at interpreter exit), and counted as live until then."""

    def __init__(self) -> None:
        self._live: set[int] = set()

    def own(self, owner: object, key: int, free: Callable[..., Any], *args: Any) -> None:
        """Run ``free(*args)`` when ``owner`` is collected; ``key`` (the workspace's address)
        is live until then. The finalizer holds ``args`` (and what they point to) alive."""
        self._live.add(key)
        weakref.finalize(owner, self._free, key, free, args)

    def _free(self, key: int, free: Callable[..., Any], args: tuple) -> None:
        self._live.discard(key)
        free(*args)

    def __len__(self) -> int:
        """How many workspaces are set up and not yet freed."""
        return len(self._live)
