"""Calls of C functions from numba nopython code, at addresses known only at run time.

numba can call a ctypes function directly, but then it embeds the function's address in
the machine code and cannot cache it (the address changes from process to process). Here
the address is an ordinary int64 argument and the call is made through an intrinsic that
casts it to a function pointer of the declared C type: the compiled code is cacheable, and
the call costs what a call from C costs.

A C type is written as a short spec, ``"i(pppi)"``: the return type, then the parameters,
with ``p`` a pointer (passed as an int64 address, e.g. ``arr.ctypes.data``), ``i`` a C int
(32 bits), ``l`` a 64-bit integer, ``d`` a double and ``v`` void (return only).

:func:`c_function` makes the caller; ``caller(address, (arg0, arg1, …))`` calls it from
compiled code with the arguments as one tuple.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_LLVM = {
    "p": ir.IntType(8).as_pointer(),
    "i": ir.IntType(32),
    "l": ir.IntType(64),
    "d": ir.DoubleType(),
    "v": ir.VoidType(),
}
_NUMBA = {"i": types.int32, "l": types.int64, "d": types.float64, "v": types.none}


def c_function(spec: str):
    """An intrinsic calling a C function of type ``spec`` (see the module docstring).

    Raises:
        ValueError: a malformed spec.
    """
    ret, _, rest = spec.partition("(")
    params = rest.rstrip(")")
    if ret not in "ildv" or len(ret) != 1 or not rest.endswith(")") or set(params) - set("pild"):
        raise ValueError(f"spec: {spec!r} is not a C function type like 'i(ppi)'")

    @intrinsic
    def call(typingctx, address, args):
        if not isinstance(address, types.Integer) or not isinstance(args, types.BaseTuple):
            return None
        if len(args) != len(params):
            return None
        sig = _NUMBA[ret](address, args)

        def codegen(context, builder, signature, llargs):
            fnty = ir.FunctionType(_LLVM[ret], [_LLVM[p] for p in params])
            fn = builder.inttoptr(llargs[0], fnty.as_pointer())
            values = []
            for j, p in enumerate(params):
                value = builder.extract_value(llargs[1], j)
                have = signature.args[1][j]
                if p == "p":
                    value = context.cast(builder, value, have, types.int64)
                    values.append(builder.inttoptr(value, _LLVM["p"]))
                else:
                    values.append(context.cast(builder, value, have, _NUMBA[p]))
            result = builder.call(fn, values)
            return context.get_dummy_value() if ret == "v" else result

        return sig, codegen

    call.__doc__ = f"Call a C function of type {spec} at an int64 address."
    return call


def _load(kind):
    @intrinsic
    def load(typingctx, address):
        if not isinstance(address, types.Integer):
            return None
        sig = kind(address)

        def codegen(context, builder, signature, llargs):
            ptr_type = context.get_value_type(kind).as_pointer()
            value = context.cast(builder, llargs[0], signature.args[0], types.int64)
            return builder.load(builder.inttoptr(value, ptr_type))

        return sig, codegen

    load.__doc__ = f"The {kind} stored at an int64 address (for fields of a C struct)."
    return load


def _copy_fixed(size: int):
    @intrinsic
    def copy(typingctx, dst, src):
        if not (isinstance(dst, types.Integer) and isinstance(src, types.Integer)):
            return None
        sig = types.none(dst, src)

        def codegen(context, builder, signature, llargs):
            d, s = (
                builder.inttoptr(context.cast(builder, v, t, types.int64), _LLVM["p"])
                for v, t in zip(llargs, signature.args, strict=True)
            )
            cgutils.raw_memcpy(builder, d, s, ir.Constant(ir.IntType(64), size), 1, align=8)
            return context.get_dummy_value()

        return sig, codegen

    copy.__doc__ = f"Copy {size} bytes between int64 addresses (a memcpy LLVM inlines)."
    return copy


@intrinsic
def copy_bytes(typingctx, dst, src, count):
    """Copy ``count`` bytes from address ``src`` to address ``dst`` (int64 addresses of
    buffers that do not overlap): one memcpy call."""
    if not all(isinstance(a, types.Integer) for a in (dst, src, count)):
        return None
    sig = types.none(dst, src, count)

    def codegen(context, builder, signature, llargs):
        d, s, k = (
            context.cast(builder, v, t, types.int64)
            for v, t in zip(llargs, signature.args, strict=True)
        )
        ptr = _LLVM["p"]
        cgutils.raw_memcpy(builder, builder.inttoptr(d, ptr), builder.inttoptr(s, ptr), k, 1)
        return context.get_dummy_value()

    return sig, codegen


_copy32 = _copy_fixed(32)
_copy16 = _copy_fixed(16)
_copy8 = _copy_fixed(8)


@njit(cache=True, inline="always")
def copy_doubles(dst: int, src: int, count: int) -> None:
    """Copy ``count`` doubles from address ``src`` to address ``dst`` (buffers that do not
    overlap) in inlined 32-byte moves, the last one ending at the last double (it may
    overlap the one before, as a libc memcpy's tail does): no call, unlike a memcpy of a
    size known only at run time, and no loop over a remainder (fewer than 4 doubles: one
    or two 16-byte moves, or one 8-byte move). Nothing outside [0, count) is read or
    written."""
    if count >= 4:
        done = 0
        while done + 4 < count:
            _copy32(dst + 8 * done, src + 8 * done)
            done += 4
        _copy32(dst + 8 * (count - 4), src + 8 * (count - 4))
    elif count >= 2:
        _copy16(dst, src)
        _copy16(dst + 8 * (count - 2), src + 8 * (count - 2))
    elif count == 1:
        _copy8(dst, src)


load_int32 = _load(types.int32)
load_int64 = _load(types.int64)
load_float64 = _load(types.float64)


def symbol_address(library: str | Path, name: str) -> int:
    """The address of the exported symbol ``name`` of the shared library ``library``.

    Raises:
        OSError: the library cannot be loaded.
        AttributeError: it does not export ``name``.
    """
    lib = ctypes.CDLL(str(library))
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value


def module_library(module) -> Path:
    """The shared object of an extension module (e.g. the ``daqp`` module's .so file)."""
    path = Path(getattr(module, "__file__", "") or "")
    if path.suffix not in (".so", ".pyd", ".dylib"):
        raise OSError(f"{getattr(module, '__name__', module)}: not an extension module ({path})")
    return path


# -- a nanosecond clock for compiled code ------------------------------------------------

_clock_gettime = c_function("i(ip)")
_CLOCK_MONOTONIC = 1


def _clock_address() -> int:
    name = ctypes.util.find_library("c")
    try:
        return symbol_address(name, "clock_gettime") if name else 0
    except (OSError, AttributeError):
        return 0


#: Address of libc's clock_gettime (0 where there is none: then the clock reads 0).
CLOCK_ADDRESS: int = _clock_address()


@njit(cache=True, inline="always")
def now_ns(clock: int, timespec: np.ndarray) -> int:
    """CLOCK_MONOTONIC in ns through clock_gettime at address ``clock`` (a vDSO call, some
    20 ns); ``timespec`` is an int64 array of length 2. Returns 0 when ``clock`` is 0."""
    if clock == 0:
        return 0
    _clock_gettime(clock, (np.int32(_CLOCK_MONOTONIC), timespec.ctypes.data))
    return timespec[0] * 1_000_000_000 + timespec[1]
