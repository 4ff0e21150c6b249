"""The kernel of osqp-compiled: one solve through OSQP's C API from compiled code.

Per solve: ``osqp_update_data_vec`` (q, l, u), ``osqp_update_data_mat`` (the values of A
when J changed, and of P when H changed, for a state made with a dense H), ``osqp_warm_start`` or
``osqp_cold_start``, ``osqp_solve``; the answer and the info are read from the solver's own
``OSQPSolution`` and ``OSQPInfo`` at the pinned offsets. The kernel is registered for
:class:`~rmpbench.backends.osqp_compiled.state.OsqpState` when this module is imported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.backends.osqp_compiled.layout import OSQP_INFTY, OSQP_STATUS
from rmpbench.backends.osqp_compiled.state import OsqpState
from rmpbench.compiled.ffi import c_function, load_float64, load_int32
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME, register_kernel
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import MAX_ITER_CODE as _MAX_ITER
from rmpbench.status import SOLVED_CODE as _SOLVED

_update_vec = c_function("i(pppp)")
_update_mat = c_function("i(pppippi)")
_warm_start = c_function("i(ppp)")
_cold_start = c_function("v(p)")
_solve = c_function("i(p)")

_OSQP_SOLVED = OSQP_STATUS["solved"]
_OSQP_SOLVED_INACCURATE = OSQP_STATUS["solved inaccurate"]
_OSQP_PRIMAL_INFEASIBLE = OSQP_STATUS["primal infeasible"]
_OSQP_PRIMAL_INFEASIBLE_INACCURATE = OSQP_STATUS["primal infeasible inaccurate"]
_OSQP_MAX_ITER = OSQP_STATUS["maximum iterations reached"]
_OSQP_TIME_LIMIT = OSQP_STATUS["run time limit reached"]


@njit(inline="always")
def status_of(status_val: int) -> int:
    """rmpbench's Status value for OSQP's status_val: solved → SOLVED, solved inaccurate →
    INACCURATE, primal infeasible (inaccurate) → INFEASIBLE, maximum iterations or time
    limit → MAX_ITER, anything else (dual infeasible, non convex, interrupted, unsolved, an
    unknown value) → FAILED."""
    if status_val == _OSQP_SOLVED:
        return _SOLVED
    if status_val == _OSQP_SOLVED_INACCURATE:
        return _INACCURATE
    if status_val == _OSQP_PRIMAL_INFEASIBLE or status_val == _OSQP_PRIMAL_INFEASIBLE_INACCURATE:
        return _INFEASIBLE
    if status_val == _OSQP_MAX_ITER or status_val == _OSQP_TIME_LIMIT:
        return _MAX_ITER
    return _FAILED


@njit(inline="always")
def _error(state, code):
    state.info[3] = -float(code)
    return np.int64(_FAILED), np.int64(-1)


@njit(inline="always")
def _send_vectors(state, qp, n, m):
    """q = c, l = [ṙ; lb], u = [ṙ; ub] (the bounds clipped to ±OSQP_INFTY) into the state's
    vectors, sent by osqp_update_data_vec; its return code."""
    q, lo, up = state.q, state.lo, state.up
    for i in range(n):
        q[i] = qp.c[i]
        lo[m + i] = max(qp.lb[i], -OSQP_INFTY)
        up[m + i] = min(qp.ub[i], OSQP_INFTY)
    for r in range(m):
        lo[r] = qp.rdot[r]
        up[r] = qp.rdot[r]
    return _update_vec(
        state.f_update_vec, (state.solver, q.ctypes.data, lo.ctypes.data, up.ctypes.data)
    )


@njit(inline="always")
def _take_h(state, qp, n):
    """For a state with a dense P (not h_identity): qp.H into state.H and its upper
    triangle, column by column, into state.Px when it differs from the H last sent;
    whether it did (P is then sent: the cost form's H changes every step)."""
    if state.h_identity:
        return False
    H, Px = state.H, state.Px
    changed = False
    k = 0
    for j in range(n):
        for i in range(j + 1):
            v = qp.H[i, j]
            if Px[k] != v:
                Px[k] = v
                changed = True
            k += 1
        for i in range(n):
            H[i, j] = qp.H[i, j]
    return changed


@njit(inline="always")
def _send_matrix(state, qp, n, m):
    """A's values column by column, [J[:, j]; 1], into state.Ax, and P's (the upper triangle
    of H, for a state with a dense P), sent by osqp_update_data_mat when they changed (or
    the state is dirty); its return code (0 when nothing was sent)."""
    Ax = state.Ax
    dirty = state.dirty[0] != 0
    changed = dirty
    k = 0
    for j in range(n):
        for r in range(m):
            v = qp.J[r, j]
            if Ax[k] != v:
                Ax[k] = v
                changed = True
            k += 1
        Ax[k] = 1.0
        k += 1
    p_changed = _take_h(state, qp, n) or (dirty and not state.h_identity)
    if not (changed or p_changed):
        return np.int32(0)
    state.dirty[0] = 1
    Px, nP = (state.Px.ctypes.data, np.int32(state.Px.shape[0])) if p_changed else (0, np.int32(0))
    Ax_p, nA = (Ax.ctypes.data, np.int32(k)) if changed else (0, np.int32(0))
    rc = _update_mat(state.f_update_mat, (state.solver, Px, 0, nP, Ax_p, 0, nA))
    if rc == 0:
        state.dirty[0] = 0
    return rc


@njit(inline="always")
def _start(state, qp, U, n, m):
    """osqp_cold_start when the state is cold or U = 0, else osqp_warm_start from U = [x; ς]
    with y_eq = −ς and the bound multipliers from stationarity, y_b = Jᵀς − Hx − c; the
    return code (0 for a cold start)."""
    cold = True
    if state.warm:
        for i in range(n + m):
            if U[i] != 0.0:
                cold = False
                break
    if cold:
        _cold_start(state.f_cold_start, (state.solver,))
        return np.int32(0)
    x0, y0 = state.x0, state.y0
    for i in range(n):
        x0[i] = U[i]
    for r in range(m):
        y0[r] = -U[n + r]
    for i in range(n):
        s = -qp.c[i]
        if state.h_identity:
            s -= U[i]
        else:
            for j in range(n):
                s -= state.H[i, j] * U[j]
        for r in range(m):
            s += qp.J[r, i] * U[n + r]
        y0[m + i] = s
    return _warm_start(state.f_warm_start, (state.solver, x0.ctypes.data, y0.ctypes.data))


@njit(inline="always")
def _answer(state, U, n, m, status):
    """Write [x; −y_eq] from OSQP's solution into U when ``status`` has an answer (solved,
    inaccurate, maximum iterations) and it is finite; the status, FAILED when it is not."""
    if not (status == _SOLVED or status == _INACCURATE or status == _MAX_ITER):
        return status
    for i in range(n):
        if not np.isfinite(load_float64(state.sol_x + 8 * i)):
            return _FAILED
    for r in range(m):
        if not np.isfinite(load_float64(state.sol_y + 8 * r)):
            return _FAILED
    for i in range(n):
        U[i] = load_float64(state.sol_x + 8 * i)
    for r in range(m):
        U[n + r] = -load_float64(state.sol_y + 8 * r)
    return status


@njit(inline="always")
def osqp_kernel(state, qp, U):
    """Send the step's q, l, u (and A's values when J changed), warm- or cold-start, solve,
    and write [x; −y_eq] (x [rad/s]) into U when OSQP has an answer (see the package
    docstring). A problem whose size is not the state's is FAILED without any OSQP call."""
    info = state.info
    for k in range(info.shape[0]):
        info[k] = np.nan
    n = qp.c.shape[0]
    m = qp.rdot.shape[0]
    if n != state.q.shape[0] or n + m != state.lo.shape[0] or U.shape[0] != n + m:
        return np.int64(_FAILED), np.int64(-1)
    rc = _send_vectors(state, qp, n, m)
    if rc == 0:
        rc = _send_matrix(state, qp, n, m)
    if rc == 0:
        rc = _start(state, qp, U, n, m)
    if rc != 0:
        return _error(state, rc)
    rc = _solve(state.f_solve, (state.solver,))
    iterations = np.int64(load_int32(state.a_iter))
    info[INFO_RESIDUAL] = load_float64(state.a_prim_res)
    info[INFO_SOLVE_TIME] = load_float64(state.a_solve_time)
    info[2] = load_float64(state.a_polish_time)
    if rc != 0:
        info[3] = -float(rc)
        return np.int64(_FAILED), iterations
    value = load_int32(state.a_status_val)
    info[3] = float(value)
    return np.int64(_answer(state, U, n, m, status_of(value))), iterations


register_kernel(OsqpState, osqp_kernel)
