"""The kernel of every C-ABI solver: one call of PREFIX_solve from compiled code, and the
checks of what it returns (see ``rmpbench_solver.h``).

Per solve the kernel puts the warm start U = [x; y] into the state's answer buffers (zero
for a cold state), fills ``rmpbench_info`` with "unknown" and calls ``PREFIX_solve`` at its
run-time address (:func:`rmpbench.compiled.ffi.c_function`) with the addresses of the
StepQP's own arrays c, J, rdot, lb and ub: nothing is copied per call (a StepQP whose
array is not C-contiguous has it copied into the state's buffer of that field). H is the
QP's own in a state made with an H (``copy_H``); a state made for H = I in every QP
(``H=None``, as every compiled state is told,
:meth:`rmpbench.compiled.solver.CompiledSolver.state`) passes the identity it was made
with.

The inputs are read only for the library; one that writes into them anyway changes only
arrays that are its own, because rmpbench hands it no others
(:attr:`rmpbench.compiled.solver.CompiledSolver.needs_private_inputs`):

- the stream pass runs over a private copy of the stream's arrays
  (:func:`rmpbench.stream.private_arrays`, one bulk copy before the pass, outside its
  clock), and its answers are checked and scored against the stream's own arrays;
- the python-api tier (:meth:`rmpbench.compiled.solver.CompiledSolver.solve`) solves a
  copy of the caller's QP, and solve_qp checks the answer on the caller's;
- the closed loop's StepQP is the loop's own buffer (``LoopWork.qp``), and
  :func:`rmpbench.scheme.build_step` rewrites c, J, rdot, lb and ub at every step (and H
  in the cost form); only the equality form's H = I is written once, and the library is
  given the state's identity instead. A scrambled field therefore changes at most that
  solver's own following steps, and the check after the loop (:mod:`rmpbench.verify`)
  rebuilds every step's QP from the trajectory and judges the answers on it;
- the bench's passes (:mod:`rmpbench.bench.abi`, :func:`rmpbench.bench.measure.batch_rate`)
  give a C-ABI state its own copy of the stream.

The answer is accepted only when the status is RMPBENCH_SOLVED and it passes the checks:
the canaries intact (nothing written before x[0] or y[0], nor past x[n−1] or y[m−1]),
every x and y finite and lb − tol ≤ x ≤ ub + tol with the StepQP's lb and ub (the arrays
the library was given: one that widened them passes this check, and the checks on
rmpbench's own QP above refuse its answer).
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
from numba import njit, types
from numba.extending import overload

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
    copy_H: pass each QP's H (a state made with an H); False: H = I in every QP, the
        library gets the state's H, the identity it was made with.
    solve_fn: address of PREFIX_solve; ws: the workspace PREFIX_setup returned.
    bound_tol: how far x may lie outside [lb, ub] [units of x] in a SOLVED answer.
    H (n, n), c (n,), J (m, n), rdot (m,), lb, ub (n,) (:data:`rmpbench.problem.QP_FIELDS`):
        H the identity a state for H = I hands the library; each buffer holds the copy of
        a StepQP array that is not C-contiguous (a contiguous one is passed itself).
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


def c_layout(a) -> bool:
    """Whether numba types ``a`` as a C-contiguous array (a constant of the compiled code:
    no test at run time; False for any other layout, which may still be contiguous)."""
    return bool(a.flags.c_contiguous)


@overload(c_layout, inline="always")
def _c_layout(a):
    layout = isinstance(a, types.Array) and a.layout == "C"
    return lambda a: layout


@njit(inline="always")
def _address1(buffer, src, count) -> int:
    """The address the library reads a 1-D float64 input at: ``src``'s own when it is
    contiguous (no copy), else ``buffer``'s after copying src[:count] into it."""
    if c_layout(src) or src.strides[0] == 8:
        return src.ctypes.data
    for i in range(count):
        buffer[i] = src[i]
    return buffer.ctypes.data


@njit(inline="always")
def _address2(buffer, src, rows, cols) -> int:
    """The address the library reads a (rows, cols) float64 matrix at: ``src``'s own when
    it is C-contiguous (no copy), else ``buffer``'s after copying src into it."""
    if c_layout(src) or (src.strides[1] == 8 and src.strides[0] == 8 * cols):
        return src.ctypes.data
    for r in range(rows):
        for j in range(cols):
            buffer[r, j] = src[r, j]
    return buffer.ctypes.data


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
    """The warm start (or zeros) into x and y, rmpbench_info as "unknown" (the canaries are
    armed already); the addresses of H, c, J, rdot, lb and ub the library reads: the
    StepQP's own arrays (no copy; a strided one is copied into the state's buffer), H the
    state's identity in a state for H = I."""
    n, m = state.n, state.m
    H_at = _address2(state.H, qp.H, n, n) if state.copy_H else state.H.ctypes.data
    addresses = (
        H_at,
        _address1(state.c, qp.c, n),
        _address2(state.J, qp.J, m, n),
        _address1(state.rdot, qp.rdot, m),
        _address1(state.lb, qp.lb, n),
        _address1(state.ub, qp.ub, n),
    )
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
    return addresses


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
    ``lb``, ``ub``: the StepQP's, the arrays the library was given (see the module
    docstring for why one that widened them gains nothing)."""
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
def _call(state, addresses) -> int:
    """PREFIX_solve on the inputs at ``addresses`` (H, c, J, rdot, lb, ub) and the state's
    answer buffers; the code it returned."""
    H_at, c_at, J_at, rdot_at, lb_at, ub_at = addresses
    return _solve(
        state.solve_fn,
        (
            state.ws,
            H_at,
            c_at,
            J_at,
            rdot_at,
            lb_at,
            ub_at,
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
        code = _call(state, _send(state, qp, U))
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
