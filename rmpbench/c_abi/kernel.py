"""The kernel of every C-ABI solver: one call of PREFIX_solve from compiled code, and the
checks of what it returns (see ``rmpbench_solver.h``).

Per solve the kernel copies the StepQP into the state's own contiguous buffers (the
library only ever sees rmpbench's copies; inlined 32-byte moves, no call), puts the warm
start U = [x; y] into x and y (zero for a cold state), fills ``rmpbench_info`` with
"unknown" and calls ``PREFIX_solve`` at its run-time address
(:func:`rmpbench.compiled.ffi.c_function`). H is copied only by a state made with an H
(``copy_H``); a state made for H = I in every QP (``H=None``, as every compiled state is
told, :meth:`rmpbench.compiled.solver.CompiledSolver.state`) keeps the identity it was
made with and skips the n² copy. A library that writes into H against the header's
"read only" can therefore change only the H of its own later solves: the buffer is that
state's alone, and every answer is judged against rmpbench's own QP (the stream's
arrays, the loop's rebuilt step), never against the state's buffers, so the harm shows
in that solver's record and nowhere else. The other inputs change from QP to QP and are
copied at every call. The answer is accepted only when the status is
RMPBENCH_SOLVED and it passes the checks: the canaries intact (nothing written before x[0]
or y[0], nor past x[n−1] or y[m−1]), every x and y finite and lb − tol ≤ x ≤ ub + tol,
with the StepQP's own lb and ub (a library that writes into its copies of the bounds
does not move them).
The checks are one branch-free pass each over the canaries and over x and y (integer
tests ORed and summed, which the compiler may reorder: no chain of float additions);
only a failed pass looks again for which check failed and where. Otherwise the status
is FAILED (or the solver's own non-solved status) and U is left as it was. The canaries
on both sides of x and y are armed when the state is made (:func:`arm_guards`) and again
after a solve that hit one: an intact canary needs no rewriting.

``state.info`` (length :data:`INFO_LENGTH`): [0] the solver's residual, [1] its solve time
[s], [2] the code PREFIX_solve returned, [3] the check that failed (a ``CHECK_*``, 0 for
none), [4] the solver's own code (``info.code``), [5] where it failed: x[i] as i ≥ 0, y[r]
as −(r + 1) (a guard: 0 for x, −1 for y).

``state.first`` keeps the first solve of the state that was not SOLVED (the compiled loop
and stream pass keep only status codes per step): [0] its index among the state's calls
(−1: none yet), [1:7] its info[2:6] and its iterations, [6] the status. Python turns it
into words after the loop (:meth:`rmpbench.c_abi.solver.CSolver.failure_note`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from rmpbench.c_abi.library import CODES, INFO
from rmpbench.compiled.ffi import c_function, copy_doubles, load_float64, load_int32, load_int64
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME, register_kernel
from rmpbench.problem import QP_FIELDS
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import MAX_ITER_CODE as _MAX_ITER
from rmpbench.status import NOT_APPLICABLE_CODE as _NOT_APPLICABLE
from rmpbench.status import SINGULAR_CODE as _SINGULAR
from rmpbench.status import SOLVED_CODE as _SOLVED

#: Length of a C-ABI state's info array, and its slots past the kernel contract's two.
INFO_LENGTH = 6
INFO_CODE = 2
INFO_CHECK = 3
INFO_OWN_CODE = 4
INFO_WHERE = 5

#: state.first: the first unsolved call of the state.
FIRST_LENGTH = 7
FIRST_CALL = 0
FIRST_CODE = 1
FIRST_CHECK = 2
FIRST_OWN_CODE = 3
FIRST_WHERE = 4
FIRST_ITERATIONS = 5
FIRST_STATUS = 6

#: Why the harness refused an answer (info[INFO_CHECK]).
CHECK_PASSED = 0
CHECK_SIZE = 1
CHECK_UNKNOWN_CODE = 2
CHECK_NOT_FINITE = 3
CHECK_BOUNDS = 4
CHECK_OVERRUN = 5
CHECK_UNDERRUN = 6

#: Entries before the start and past the end of x and of y that must come back untouched.
GUARD = 4
#: The value written there (finite, and not one a solver computes by chance).
CANARY = -7.0e307
_CANARY_BITS = int(np.array(CANARY).view(np.int64))
#: The exponent bits of a float64: all set in an infinity or a NaN, and only there.
_EXPONENT = 0x7FF0000000000000

_solve = c_function("i(pppppppppip)")

_C_SOLVED = CODES["RMPBENCH_SOLVED"]
_C_MAX_ITER = CODES["RMPBENCH_MAX_ITER"]
_C_INFEASIBLE = CODES["RMPBENCH_INFEASIBLE"]
_C_SINGULAR = CODES["RMPBENCH_SINGULAR"]
_C_INACCURATE = CODES["RMPBENCH_INACCURATE"]
_C_UNSUPPORTED = CODES["RMPBENCH_UNSUPPORTED"]
_INFO_ITERATIONS = INFO.offsets["iterations"]
_INFO_CODE = INFO.offsets["code"]
_INFO_SOLVE_TIME = INFO.offsets["solve_time"] // 8
_INFO_RESIDUAL = INFO.offsets["residual"] // 8
#: The first word of rmpbench_info as "unknown": iterations −1 (low half), code 0.
_INFO_UNKNOWN_WORD = 0xFFFFFFFF


_FIELDS = [("n", int), ("m", int), ("warm", bool), ("copy_H", bool), ("solve_fn", int)]
_FIELDS += [("ws", int), ("bound_tol", float), *((f, np.ndarray) for f in QP_FIELDS)]
_FIELDS += [(f, np.ndarray) for f in ("x", "y", "cinfo", "cinfo_f", "info", "first", "calls")]


CAbiState = NamedTuple("CAbiState", _FIELDS)
CAbiState.__doc__ = """One workspace of a C-ABI solver for problems of n variables and m
equality rows.

Attributes:
    n, m: sizes; warm: pass the warm start and warm = 1 (else zeros and warm = 0).
    copy_H: copy each QP's H (a state made with an H); False: H = I in every QP, the
        state's H stays the identity it was made with.
    solve_fn: address of PREFIX_solve; ws: the workspace PREFIX_setup returned.
    bound_tol: how far x may lie outside [lb, ub] [units of x] in a SOLVED answer.
    H (n, n), c (n,), J (m, n), rdot (m,), lb, ub (n,) (:data:`rmpbench.problem.QP_FIELDS`):
        the copies the library reads.
    x (GUARD + n + GUARD,), y (GUARD + m + GUARD,): the answer buffers, canaries on both
        sides (the library gets the addresses of x[GUARD] and y[GUARD]).
    cinfo (3,) int64 and cinfo_f, a float64 view of it: the rmpbench_info struct.
    info (INFO_LENGTH,), first (FIRST_LENGTH,), calls (1,) int64: see the module docstring
        (calls: how many calls the state made).
"""


@njit(inline="always")
def status_of(code: int) -> int:
    """rmpbench's Status value of a code PREFIX_solve returned: SOLVED, MAX_ITER,
    INFEASIBLE, SINGULAR and INACCURATE as their names say; UNSUPPORTED → NOT_APPLICABLE
    (the solver does not take this problem: "n/a", e.g. a dense H for a diagonal-only
    method); FAILED and any other value → FAILED."""
    if code == _C_SOLVED:
        return _SOLVED
    if code == _C_MAX_ITER:
        return _MAX_ITER
    if code == _C_INFEASIBLE:
        return _INFEASIBLE
    if code == _C_SINGULAR:
        return _SINGULAR
    if code == _C_INACCURATE:
        return _INACCURATE
    if code == _C_UNSUPPORTED:
        return _NOT_APPLICABLE
    return _FAILED


@njit(inline="always")
def known_code(code: int) -> bool:
    """Whether ``code`` is one of the header's status codes."""
    return (_C_SOLVED <= code <= _C_INACCURATE) or code == _C_UNSUPPORTED


@njit(inline="always")
def _copy1(dst, src, count):
    """dst[:count] = src[:count] (1-D float64): one memcpy when src is contiguous."""
    if src.strides[0] == 8:
        copy_doubles(dst.ctypes.data, src.ctypes.data, count)
    else:
        for i in range(count):
            dst[i] = src[i]


@njit(inline="always")
def _copy2(dst, src, rows, cols):
    """dst = src for a (rows, cols) float64 matrix: one memcpy when src is C-contiguous."""
    if src.strides[1] == 8 and src.strides[0] == 8 * cols:
        copy_doubles(dst.ctypes.data, src.ctypes.data, rows * cols)
    else:
        for r in range(rows):
            for j in range(cols):
                dst[r, j] = src[r, j]


@njit(inline="always")
def arm_guards(state):
    """Write the canaries on both sides of x and y (at the state's making, and again after
    a solve that hit one: an intact canary needs no rewriting)."""
    n, m, x, y = state.n, state.m, state.x, state.y
    for g in range(GUARD):
        x[g] = CANARY
        x[GUARD + n + g] = CANARY
        y[g] = CANARY
        y[GUARD + m + g] = CANARY


@njit(inline="always")
def _send(state, qp, U):
    """The StepQP into the state's copies, the warm start (or zeros) into x and y,
    rmpbench_info as "unknown" (the canaries are armed already)."""
    n, m = state.n, state.m
    if state.copy_H:
        _copy2(state.H, qp.H, n, n)
    _copy2(state.J, qp.J, m, n)
    _copy1(state.c, qp.c, n)
    _copy1(state.lb, qp.lb, n)
    _copy1(state.ub, qp.ub, n)
    _copy1(state.rdot, qp.rdot, m)
    x_at, y_at = state.x.ctypes.data + 8 * GUARD, state.y.ctypes.data + 8 * GUARD
    if state.warm and U.strides[0] == 8:
        copy_doubles(x_at, U.ctypes.data, n)
        copy_doubles(y_at, U.ctypes.data + 8 * n, m)
    else:
        for i in range(n):
            state.x[GUARD + i] = U[i] if state.warm else 0.0
        for r in range(m):
            state.y[GUARD + r] = U[n + r] if state.warm else 0.0
    state.cinfo[0] = _INFO_UNKNOWN_WORD
    state.cinfo_f[_INFO_SOLVE_TIME] = np.nan
    state.cinfo_f[_INFO_RESIDUAL] = np.nan


@njit(inline="always")
def _refuse(info, check, where):
    info[INFO_CHECK] = check
    info[INFO_WHERE] = where
    return _FAILED


@njit(inline="always")
def _guards_intact(state) -> bool:
    """Whether every canary came back: their bits XOR the canary's, ORed (one branch-free
    pass of 4·GUARD loads)."""
    x_at, y_at = state.x.ctypes.data, state.y.ctypes.data
    x_end, y_end = x_at + 8 * (GUARD + state.n), y_at + 8 * (GUARD + state.m)
    bits = np.int64(0)
    for g in range(GUARD):
        bits |= load_int64(x_at + 8 * g) ^ _CANARY_BITS
        bits |= load_int64(x_end + 8 * g) ^ _CANARY_BITS
        bits |= load_int64(y_at + 8 * g) ^ _CANARY_BITS
        bits |= load_int64(y_end + 8 * g) ^ _CANARY_BITS
    return bits == 0


@njit(inline="always")
def _answer_fits(state, lb, ub) -> bool:
    """Whether every x and y is finite and lb − tol ≤ x ≤ ub + tol, in one branch-free
    pass: an entry whose exponent bits are all set (an infinity or a NaN) and each bound
    test that fails add one to an integer count (integer sums: no chain of float adds).
    ``lb``, ``ub``: the StepQP's own (not the copies the library was given and may have
    written)."""
    tol = state.bound_tol
    x_at, y_at = state.x.ctypes.data + 8 * GUARD, state.y.ctypes.data + 8 * GUARD
    refused = 0
    for i in range(state.n):
        v = load_float64(x_at + 8 * i)
        refused += (load_int64(x_at + 8 * i) & _EXPONENT) == _EXPONENT
        refused += (v < lb[i] - tol) + (v > ub[i] + tol)
    for r in range(state.m):
        refused += (load_int64(y_at + 8 * r) & _EXPONENT) == _EXPONENT
    return refused == 0


@njit(inline="never")
def _which_guard(state) -> tuple:
    """(CHECK_UNDERRUN or CHECK_OVERRUN, 0 for x or −1 for y) of the first canary hit."""
    n, x, y = state.n, state.x, state.y
    for g in range(GUARD):
        if x[g] != CANARY:
            return CHECK_UNDERRUN, 0
        if y[g] != CANARY:
            return CHECK_UNDERRUN, -1
        if x[GUARD + n + g] != CANARY:
            return CHECK_OVERRUN, 0
    return CHECK_OVERRUN, -1


@njit(inline="never")
def _which_entry(state, lb, ub) -> tuple:
    """(CHECK_NOT_FINITE or CHECK_BOUNDS, where) of the first entry of x or y refused."""
    n, x, y = state.n, state.x, state.y
    for i in range(n):
        if not np.isfinite(x[GUARD + i]):
            return CHECK_NOT_FINITE, i
    for r in range(state.m):
        if not np.isfinite(y[GUARD + r]):
            return CHECK_NOT_FINITE, -(r + 1)
    tol = state.bound_tol
    for i in range(n):
        if not (lb[i] - tol <= x[GUARD + i] <= ub[i] + tol):
            return CHECK_BOUNDS, i
    return CHECK_BOUNDS, 0


@njit(inline="always")
def _checked(state, qp, code):
    """The status of a solve that returned ``code``, after the checks (see the module
    docstring); info[INFO_CHECK] and info[INFO_WHERE] say which failed."""
    info = state.info
    info[INFO_CHECK] = CHECK_PASSED
    info[INFO_WHERE] = np.nan
    if not _guards_intact(state):
        check, where = _which_guard(state)
        arm_guards(state)
        return _refuse(info, check, where)
    if code == _C_SOLVED:
        if _answer_fits(state, qp.lb, qp.ub):
            return _SOLVED
        check, where = _which_entry(state, qp.lb, qp.ub)
        return _refuse(info, check, where)
    if not known_code(code):
        return _refuse(info, CHECK_UNKNOWN_CODE, -1)
    return status_of(code)


@njit(inline="always")
def _call(state) -> int:
    """PREFIX_solve on the state's buffers; the code it returned."""
    return _solve(
        state.solve_fn,
        (
            state.ws,
            state.H.ctypes.data,
            state.c.ctypes.data,
            state.J.ctypes.data,
            state.rdot.ctypes.data,
            state.lb.ctypes.data,
            state.ub.ctypes.data,
            state.x.ctypes.data + 8 * GUARD,
            state.y.ctypes.data + 8 * GUARD,
            np.int32(1 if state.warm else 0),
            state.cinfo.ctypes.data,
        ),
    )


@njit(inline="never")
def _keep_first(state, status, iterations):
    """Record the state's first unsolved call in state.first (see the module docstring)."""
    first, info = state.first, state.info
    if first[FIRST_CALL] < 0:
        first[FIRST_CALL] = state.calls[0]
        first[FIRST_CODE] = info[INFO_CODE]
        first[FIRST_CHECK] = info[INFO_CHECK]
        first[FIRST_OWN_CODE] = info[INFO_OWN_CODE]
        first[FIRST_WHERE] = info[INFO_WHERE]
        first[FIRST_ITERATIONS] = iterations
        first[FIRST_STATUS] = status


@njit(inline="always")
def c_abi_kernel(state, qp, U):
    """Solve ``qp`` through PREFIX_solve into U = [x; y] (SOLVED only, after the checks);
    (Status value, the solver's iterations). A problem of another size than the state's is
    FAILED without a call."""
    info = state.info
    n, m = state.n, state.m
    if qp.c.shape[0] != n or qp.rdot.shape[0] != m or U.shape[0] != n + m:
        for j in range(INFO_LENGTH):
            info[j] = np.nan
        status, iterations = _refuse(info, CHECK_SIZE, -1), -1
    else:
        _send(state, qp, U)
        code = _call(state)
        address = state.cinfo.ctypes.data
        iterations = load_int32(address + _INFO_ITERATIONS)
        info[INFO_CODE] = code
        info[INFO_OWN_CODE] = load_int32(address + _INFO_CODE)
        seconds = state.cinfo_f[_INFO_SOLVE_TIME]
        info[INFO_SOLVE_TIME] = seconds if seconds >= 0.0 and seconds - seconds == 0.0 else np.nan
        residual = state.cinfo_f[_INFO_RESIDUAL]
        info[INFO_RESIDUAL] = residual if residual - residual == 0.0 else np.nan
        status = _checked(state, qp, code)
        if status == _SOLVED:
            if U.strides[0] == 8:
                copy_doubles(U.ctypes.data, state.x.ctypes.data + 8 * GUARD, n)
                copy_doubles(U.ctypes.data + 8 * n, state.y.ctypes.data + 8 * GUARD, m)
            else:
                for i in range(n):
                    U[i] = state.x[GUARD + i]
                for r in range(m):
                    U[n + r] = state.y[GUARD + r]
        else:
            _keep_first(state, status, iterations)
    state.calls[0] += 1
    return np.int64(status), np.int64(iterations)


register_kernel(CAbiState, c_abi_kernel)
