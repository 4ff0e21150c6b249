"""The kernel of every C-ABI solver: one call of PREFIX_solve from compiled code, and the
checks of what it returns (see ``rmpbench_solver.h``).

Per solve the kernel copies the StepQP into the state's own contiguous buffers (the
library only ever sees rmpbench's copies), puts the warm start U = [x; y] into x and y
(zero for a cold state), fills ``rmpbench_info`` with "unknown", writes a canary past the
ends of x and y, and calls ``PREFIX_solve`` at its run-time address
(:func:`rmpbench.compiled.ffi.c_function`). The answer is accepted only when the status is
RMPBENCH_SOLVED and it passes the checks: every x and y finite, lb − tol ≤ x ≤ ub + tol,
the canaries intact (nothing written past x[n−1] or y[m−1]). Otherwise the status is FAILED
(or the solver's own non-solved status) and U is left as it was.

``state.info`` (length :data:`INFO_LENGTH`): [0] the solver's residual, [1] its solve time
[s], [2] the code PREFIX_solve returned, [3] the check that failed (a ``CHECK_*``, 0 for
none), [4] the solver's own code (``info.code``), [5] where it failed: x[i] as i ≥ 0, y[r]
as −(r + 1) (an overrun: 0 past x, −1 past y).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from rmpbench.c_abi.library import CODES, INFO
from rmpbench.compiled.ffi import c_function, load_int32
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME, register_kernel
from rmpbench.status import Status

#: Length of a C-ABI state's info array, and its slots past the kernel contract's two.
INFO_LENGTH = 6
INFO_CODE = 2
INFO_CHECK = 3
INFO_OWN_CODE = 4
INFO_WHERE = 5

#: Why the harness refused an answer (info[INFO_CHECK]).
CHECK_PASSED = 0
CHECK_SIZE = 1
CHECK_UNKNOWN_CODE = 2
CHECK_NOT_FINITE = 3
CHECK_BOUNDS = 4
CHECK_OVERRUN = 5

#: Entries past the ends of x and y that must come back untouched.
GUARD = 8
#: The value written there (finite, and not one a solver computes by chance).
CANARY = -7.0e307

_solve = c_function("i(pppppppppip)")

_SOLVED = int(Status.SOLVED)
_MAX_ITER = int(Status.MAX_ITER)
_INFEASIBLE = int(Status.INFEASIBLE)
_SINGULAR = int(Status.SINGULAR)
_FAILED = int(Status.FAILED)
_INACCURATE = int(Status.INACCURATE)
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


class CAbiState(NamedTuple):
    """One workspace of a C-ABI solver for problems of n variables and m equality rows.

    Attributes:
        n, m: sizes; warm: pass the warm start and warm = 1 (else zeros and warm = 0).
        solve_fn: address of PREFIX_solve; ws: the workspace PREFIX_setup returned.
        bound_tol: how far x may lie outside [lb, ub] [units of x] in a SOLVED answer.
        H (n, n), c (n,), J (m, n), rdot (m,), lb, ub (n,): the copies the library reads.
        x (n + GUARD,), y (m + GUARD,): the answer buffers, canaries past the ends.
        cinfo (3,) int64 and cinfo_f, a float64 view of it: the rmpbench_info struct.
        info (INFO_LENGTH,): see the module docstring.
    """

    n: int
    m: int
    warm: bool
    solve_fn: int
    ws: int
    bound_tol: float
    H: np.ndarray
    c: np.ndarray
    J: np.ndarray
    rdot: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    x: np.ndarray
    y: np.ndarray
    cinfo: np.ndarray
    cinfo_f: np.ndarray
    info: np.ndarray


@njit(inline="always")
def status_of(code: int) -> int:
    """rmpbench's Status value of a code PREFIX_solve returned: SOLVED, MAX_ITER,
    INFEASIBLE, SINGULAR and INACCURATE as their names say; FAILED, UNSUPPORTED and any
    other value → FAILED."""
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
    return _FAILED


@njit(inline="always")
def known_code(code: int) -> bool:
    """Whether ``code`` is one of the header's status codes."""
    return (_C_SOLVED <= code <= _C_INACCURATE) or code == _C_UNSUPPORTED


@njit(inline="always")
def _send(state, qp, U):
    """The StepQP into the state's copies, the warm start (or zeros) into x and y, the
    canaries past their ends, rmpbench_info as "unknown"."""
    n, m = state.n, state.m
    for i in range(n):
        state.c[i] = qp.c[i]
        state.lb[i] = qp.lb[i]
        state.ub[i] = qp.ub[i]
        state.x[i] = U[i] if state.warm else 0.0
        for j in range(n):
            state.H[i, j] = qp.H[i, j]
    for r in range(m):
        state.rdot[r] = qp.rdot[r]
        state.y[r] = U[n + r] if state.warm else 0.0
        for j in range(n):
            state.J[r, j] = qp.J[r, j]
    for g in range(GUARD):
        state.x[n + g] = CANARY
        state.y[m + g] = CANARY
    state.cinfo[0] = _INFO_UNKNOWN_WORD
    state.cinfo_f[_INFO_SOLVE_TIME] = np.nan
    state.cinfo_f[_INFO_RESIDUAL] = np.nan


@njit(inline="always")
def _refuse(info, check, where):
    info[INFO_CHECK] = check
    info[INFO_WHERE] = where
    return _FAILED


@njit(inline="always")
def _checked(state, qp, code):
    """The status of a solve that returned ``code``, after the checks (see the module
    docstring); info[INFO_CHECK] and info[INFO_WHERE] say which failed."""
    n, m, info = state.n, state.m, state.info
    info[INFO_CHECK] = CHECK_PASSED
    for g in range(GUARD):
        if state.x[n + g] != CANARY:
            return _refuse(info, CHECK_OVERRUN, 0)
        if state.y[m + g] != CANARY:
            return _refuse(info, CHECK_OVERRUN, -1)
    if not known_code(code):
        return _refuse(info, CHECK_UNKNOWN_CODE, -1)
    if code != _C_SOLVED:
        return status_of(code)
    for i in range(n):
        if not np.isfinite(state.x[i]):
            return _refuse(info, CHECK_NOT_FINITE, i)
    for r in range(m):
        if not np.isfinite(state.y[r]):
            return _refuse(info, CHECK_NOT_FINITE, -(r + 1))
    tol = state.bound_tol
    for i in range(n):
        if not (qp.lb[i] - tol <= state.x[i] <= qp.ub[i] + tol):
            return _refuse(info, CHECK_BOUNDS, i)
    return _SOLVED


@njit(inline="always")
def c_abi_kernel(state, qp, U):
    """Solve ``qp`` through PREFIX_solve into U = [x; y] (SOLVED only, after the checks);
    (Status value, the solver's iterations). A problem of another size than the state's is
    FAILED without a call."""
    info = state.info
    for k in range(info.shape[0]):
        info[k] = np.nan
    n, m = state.n, state.m
    if qp.c.shape[0] != n or qp.rdot.shape[0] != m or U.shape[0] != n + m:
        return np.int64(_refuse(info, CHECK_SIZE, -1)), np.int64(-1)
    _send(state, qp, U)
    code = _solve(
        state.solve_fn,
        (
            state.ws,
            state.H.ctypes.data,
            state.c.ctypes.data,
            state.J.ctypes.data,
            state.rdot.ctypes.data,
            state.lb.ctypes.data,
            state.ub.ctypes.data,
            state.x.ctypes.data,
            state.y.ctypes.data,
            np.int32(1 if state.warm else 0),
            state.cinfo.ctypes.data,
        ),
    )
    address = state.cinfo.ctypes.data
    iterations = np.int64(load_int32(address + _INFO_ITERATIONS))
    info[INFO_CODE] = code
    info[INFO_OWN_CODE] = load_int32(address + _INFO_CODE)
    seconds = state.cinfo_f[_INFO_SOLVE_TIME]
    if np.isfinite(seconds) and seconds >= 0.0:
        info[INFO_SOLVE_TIME] = seconds
    residual = state.cinfo_f[_INFO_RESIDUAL]
    if np.isfinite(residual):
        info[INFO_RESIDUAL] = residual
    status = _checked(state, qp, code)
    if status == _SOLVED:
        for i in range(n):
            U[i] = state.x[i]
        for r in range(m):
            U[n + r] = state.y[r]
    return np.int64(status), iterations


register_kernel(CAbiState, c_abi_kernel)
