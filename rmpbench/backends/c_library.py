"""The one scaffold of the compiled-tier adapters that call a C library.

daqp-compiled, osqp-compiled and quadprog-compiled (and the C ABI of :mod:`rmpbench.c_abi`)
each call a shared object: through ctypes from Python (setup, checks, teardown) and at raw
addresses from compiled code (:mod:`rmpbench.compiled.ffi`). What they do alike is here:

- :class:`Struct`, the one layout model: a C struct as its field list, with the offsets and
  size that C's natural alignment gives on an LP64 target (x86-64, AArch64), and the reads
  and writes of its fields in numpy byte buffers;
- :class:`PinnedLibrary`, the pinned library: the installed distribution's version gate,
  its extension module's shared object, the symbols the adapter calls and their ctypes
  prototypes, loaded once; :meth:`PinnedLibrary.check` runs the adapter's own checks of its
  layouts on a fresh load and gives the reason it does not fit;
- a settings struct filled by the library's own defaults function, and the check that those
  defaults read back at the pinned offsets (:func:`settings_buffer`, :func:`check_defaults`);
- :class:`Workspaces`, C memory freed when the Python object that owns it is collected.

The settings a solver takes are checked once, against its spec, by
:meth:`rmpbench.compiled.solver.CompiledSolver.state` before any state is made; an adapter's
state factory does not check them again.
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.metadata
import weakref
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.compiled.ffi import module_library, symbol_address
from rmpbench.compiled.solver import Unavailable

#: A ctypes prototype: (argtypes, or None to leave them undeclared; restype).
Prototype = tuple[list | None, Any]

# -- C structs -----------------------------------------------------------------------------

#: C kinds: (size, alignment) in bytes on an LP64 target. "int" and "enum" are 32-bit,
#: "int64" a 64-bit integer, "double" a C double, "ptr" a pointer, "char32" char[32].
KINDS: dict[str, tuple[int, int]] = {
    "int": (4, 4),
    "enum": (4, 4),
    "int64": (8, 8),
    "double": (8, 8),
    "ptr": (8, 8),
    "char32": (32, 1),
}

#: numpy types of the kinds that are numbers.
_DTYPES: dict[str, Any] = {
    "int": np.int32,
    "enum": np.int32,
    "int64": np.int64,
    "double": np.float64,
    "ptr": np.int64,
}


@dataclass(frozen=True)
class Struct:
    """A C struct: its fields in declaration order, their byte offsets and kinds, its size.

    Made by :func:`struct` from the field list, by C's natural alignment without packing.
    """

    name: str
    fields: tuple[tuple[str, str], ...]
    offsets: dict[str, int] = field(compare=False)
    kinds: dict[str, str] = field(compare=False)
    size: int

    def read(self, buf: np.ndarray, name: str) -> Any:
        """Field ``name`` of this struct held in ``buf`` (bytes of any dtype): a Python int
        or float, or a str for a char array (up to its first NUL)."""
        kind, offset = self.kinds[name], self.offsets[name]
        if kind in _DTYPES:
            return read_field(buf, offset, _DTYPES[kind])
        raw = bytes(buf.view(np.uint8)[offset : offset + KINDS[kind][0]])
        return raw.split(b"\0", 1)[0].decode(errors="replace")

    def write(self, buf: np.ndarray, name: str, value: Any) -> None:
        """Write ``value`` into field ``name`` of this struct held in ``buf``."""
        kind = self.kinds[name]
        if kind not in _DTYPES:
            raise TypeError(f"{self.name}.{name}: cannot write a {kind}")
        convert = float if kind == "double" else int
        write_field(buf, self.offsets[name], _DTYPES[kind], convert(value))

    def buffer(self) -> np.ndarray:
        """Zeroed bytes for one struct, 8-byte aligned (an int64 array)."""
        return np.zeros(-(-self.size // 8), dtype=np.int64)

    def at(self, address: int) -> np.ndarray:
        """The bytes of this struct at ``address`` (uint8, a view of C memory, no copy)."""
        return np.ctypeslib.as_array((ctypes.c_uint8 * self.size).from_address(address))


def struct(name: str, fields: Iterable[tuple[str, str]]) -> Struct:
    """The layout of struct ``name`` with ``fields`` ((field, kind of :data:`KINDS`), in
    declaration order): each field at the next multiple of its alignment, the size rounded
    up to the largest alignment."""
    fields = tuple(fields)
    offset, align_max = 0, 1
    offsets, kinds = {}, {}
    for name_, kind in fields:
        size, align = KINDS[kind]
        offset = -(-offset // align) * align
        offsets[name_], kinds[name_] = offset, kind
        offset += size
        align_max = max(align_max, align)
    return Struct(name, fields, offsets, kinds, -(-offset // align_max) * align_max)


def check_sizes(layouts: Mapping[str, Struct], pinned: Mapping[str, int]) -> str | None:
    """None when every struct of ``layouts`` has its ``pinned`` size [bytes], else which not."""
    for name, lay in layouts.items():
        if lay.size != pinned[name]:
            return f"layout of {name} has {lay.size} bytes, pinned {pinned[name]}"
    return None


def read_field(buf: np.ndarray, offset: int, dtype: Any) -> Any:
    """The value of C type ``dtype`` (a numpy dtype) at byte ``offset`` of the struct held
    in ``buf`` (an array of any dtype), as a Python int or float."""
    kind = np.dtype(dtype)
    return buf.view(np.uint8)[offset : offset + kind.itemsize].view(kind)[0].item()


def write_field(buf: np.ndarray, offset: int, dtype: Any, value: Any) -> None:
    """Write ``value`` as C type ``dtype`` at byte ``offset`` of the struct held in ``buf``."""
    kind = np.dtype(dtype)
    buf.view(np.uint8)[offset : offset + kind.itemsize].view(kind)[0] = value


# -- the pinned library --------------------------------------------------------------------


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


@dataclass(frozen=True)
class Library:
    """A loaded C library: its shared object, the installed distribution's version, the
    C library's own version string (None where it is not checked), the symbols' addresses
    and a ctypes handle (for Python-side calls only)."""

    path: Path
    package_version: str
    c_version: str | None
    address: dict[str, int]
    cdll: ctypes.CDLL


@dataclass(frozen=True)
class CVersion:
    """The C library's own version check: ``symbol`` (a ``const char *f(void)``) must
    return ``expected[package version]``; ``label`` names the library in messages."""

    label: str
    symbol: str
    expected: Mapping[str, str]


#: A check of a loaded library: None when it passes, else why not.
Check = Callable[[Library], str | None]


class PinnedLibrary:
    """The C library of an installed wheel, pinned to versions whose layouts were checked.

    Args:
        name: the adapter's registry name (the prefix of its Unavailable messages).
        distribution: the distribution (wheel) that ships the library, e.g. "daqp".
        module: the extension module whose shared object holds the C library.
        versions: the distribution versions the adapter is pinned to.
        symbols: every C function the adapter calls (each must be exported).
        prototypes: ctypes prototypes of the functions called from Python.
        c_version: the C library's own version check, if any.
        pinned: what the versions pin, for the message of another version.
        hint: said after "is not installed" (e.g. which extra installs it).

    A plain object (not frozen), so that a test can patch ``installed_version`` or
    ``symbols`` on it.
    """

    def __init__(
        self,
        name: str,
        distribution: str,
        module: str,
        versions: Collection[str],
        symbols: tuple[str, ...],
        prototypes: Mapping[str, Prototype] | None = None,
        *,
        c_version: CVersion | None = None,
        pinned: str = "the struct layouts are pinned to",
        hint: str = "",
    ) -> None:
        self.name = name
        self.distribution = distribution
        self.module = module
        self.versions = versions
        self.symbols = symbols
        self.prototypes = dict(prototypes or {})
        self.c_version = c_version
        self.pinned = pinned
        self.hint = hint
        self._loaded: Library | None = None

    def installed_version(self) -> str | None:
        """The installed distribution's version, None when it is not installed."""
        return installed_version(self.distribution)

    def open(self) -> Library:
        """The library, loaded once (version gate, shared object, symbols, C version; the
        adapter's layout checks are :meth:`check`'s).

        Raises:
            Unavailable: the message says why (without the adapter's name).
        """
        if self._loaded is None:
            self._loaded = self._load()
        return self._loaded

    def check(self, *checks: Check) -> str | None:
        """None when a fresh load passes the gate and every one of ``checks``, else the first
        reason; the library passing is what :meth:`open` gives from then on."""
        try:
            lib = self._load()
        except Unavailable as exc:
            return str(exc)
        for check in checks:
            reason = check(lib)
            if reason is not None:
                return reason
        self._loaded = lib
        return None

    def _load(self) -> Library:
        version = self.installed_version()
        if version is None:
            raise Unavailable(f"{self.distribution} is not installed{self.hint}")
        if version not in self.versions:
            raise Unavailable(
                f"{self.distribution} {version} is installed; {self.pinned} "
                f"{', '.join(self.versions)}"
            )
        try:
            path = extension_library(self.module)
        except (ImportError, OSError) as exc:
            raise Unavailable(f"cannot load {self.module}'s shared object: {exc}") from None
        address = symbol_addresses(path, self.symbols)
        cdll = load_cdll(path, self.prototypes)
        return Library(path, version, self._c_version(cdll, version), address, cdll)

    def _c_version(self, cdll: ctypes.CDLL, version: str) -> str | None:
        if self.c_version is None:
            return None
        function = getattr(cdll, self.c_version.symbol)
        function.restype = ctypes.c_char_p
        got = function().decode()
        expected = self.c_version.expected[version]
        if got != expected:
            raise Unavailable(
                f"{self.distribution} {version} carries {self.c_version.label} {got}, "
                f"expected {expected}"
            )
        return got


def require(reason: str | None, prefix: str = "") -> None:
    """Raise Unavailable(prefix + reason) when a check gave a reason (else do nothing)."""
    if reason is not None:
        raise Unavailable(f"{prefix}{reason}")


# -- settings structs ----------------------------------------------------------------------


def settings_buffer(
    lay: Struct, fill_defaults: Callable[[ctypes.c_void_p], Any], settings: Mapping[str, Any]
) -> np.ndarray:
    """A settings struct ``lay``: the library's defaults (``fill_defaults`` called with its
    address), then each of ``settings`` (field name → value) written."""
    buf = lay.buffer()
    fill_defaults(ctypes.c_void_p(buf.ctypes.data))
    for name, value in settings.items():
        lay.write(buf, name, value)
    return buf


def check_defaults(
    fill_defaults: Callable[[ctypes.c_void_p], Any],
    lay: Struct,
    defaults: Mapping[str, Any],
    *,
    function: str,
    rtol: float = 0.0,
) -> str | None:
    """None when ``function`` (called as ``fill_defaults``) writes ``defaults`` into the
    fields of ``lay`` (to a relative ``rtol``; 0: exactly) and nothing past its size (a
    guard of 64 bytes is watched), else what differs."""
    guard, sentinel = 64, 0xA5
    buf = np.full(lay.size + guard, sentinel, dtype=np.uint8)
    fill_defaults(ctypes.c_void_p(buf.ctypes.data))
    if np.any(buf[lay.size :] != sentinel):
        return f"{function} writes past the {lay.size} bytes of {lay.name}"
    for name, expected in defaults.items():
        got = lay.read(buf, name)
        if not np.isclose(got, expected, rtol=rtol, atol=0.0):
            return (
                f"{lay.name}.{name} at offset {lay.offsets[name]} reads {got!r}, expected the "
                f"default {expected!r}: the layout does not fit"
            )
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
