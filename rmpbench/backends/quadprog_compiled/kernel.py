"""The kernel of quadprog-compiled: one solve by qpgen2_ from compiled code, registered for
:class:`~rmpbench.backends.quadprog_compiled.state.QuadprogState` when this module is
imported."""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.backends.quadprog_compiled.qpgen2 import call_qpgen2
from rmpbench.backends.quadprog_compiled.state import (
    CODE_NOT_CALLED,
    CODE_NOT_FINITE,
    CODE_SIZE_MISMATCH,
    INFO_CODE,
    INFO_DROPS,
    QuadprogState,
)
from rmpbench.compiled.kernels import register_kernel
from rmpbench.status import Status

_SOLVED = np.int64(Status.SOLVED)
_INFEASIBLE = np.int64(Status.INFEASIBLE)
_FAILED = np.int64(Status.FAILED)


@njit(inline="always")
def _send_problem(state, qp, n, m):
    """qpgen2_'s inputs from the StepQP: G = R⁻¹ of the state (when warm and the QP's H is
    the state's H0) or H (column-major), av = −c, C's J rows, bv = [rdot; lb; −ub]; whether
    G is the factor (qpgen2_'s ``factorized``)."""
    G = state.G
    use_factor = state.warm
    if use_factor:
        for i in range(n):
            for j in range(n):
                if qp.H[i, j] != state.H0[i, j]:
                    use_factor = False
    if use_factor:
        for k in range(n * n):
            G[k] = state.Rinv[k]
    else:
        for j in range(n):
            for i in range(n):
                G[i + j * n] = qp.H[i, j]
    C = state.C
    b = state.b
    for i in range(n):
        state.a[i] = -qp.c[i]
        b[m + i] = qp.lb[i]
        b[m + n + i] = -qp.ub[i]
    for r in range(m):
        b[r] = qp.rdot[r]
        for i in range(n):
            C[r, i] = qp.J[r, i]
    return use_factor


@njit(inline="always")
def _answer(state, U, n, m):
    """Write U = [x; λ[:m]] of a solve that returned 0; SOLVED, or FAILED (U untouched,
    info[INFO_CODE] = CODE_NOT_FINITE) when x or λ[:m] is not finite."""
    for i in range(n):
        if not np.isfinite(state.x[i]):
            state.info[INFO_CODE] = CODE_NOT_FINITE
            return _FAILED
    for r in range(m):
        if not np.isfinite(state.lagr[r]):
            state.info[INFO_CODE] = CODE_NOT_FINITE
            return _FAILED
    for i in range(n):
        U[i] = state.x[i]
    for r in range(m):
        U[n + r] = state.lagr[r]
    return _SOLVED


@njit(inline="always")
def quadprog_kernel(state, qp, U):
    """One solve of ``qp`` by qpgen2_ into U = [x; ς] (see the package docstring).

    Returns (Status value, iter[0]): 0 → SOLVED, 1 → INFEASIBLE, 2 and anything else →
    FAILED; a size other than the state's, or a non-finite answer, is FAILED too. U is
    written only when SOLVED.
    """
    n = state.n
    m = state.m
    info = state.info
    info[INFO_CODE] = CODE_NOT_CALLED
    info[INFO_DROPS] = np.nan
    if qp.c.shape[0] != n or qp.rdot.shape[0] != m or U.shape[0] != n + m:
        info[INFO_CODE] = CODE_SIZE_MISMATCH
        return _FAILED, np.int64(-1)
    use_factor = _send_problem(state, qp, n, m)
    code = call_qpgen2(
        state.address,
        state.G,
        state.a,
        n,
        state.x,
        state.lagr,
        state.obj,
        state.C,
        state.b,
        m + 2 * n,
        m,
        state.iact,
        state.nact,
        state.iters,
        state.work,
        1 if use_factor else 0,
    )
    info[INFO_CODE] = code
    info[INFO_DROPS] = state.iters[1]
    iterations = np.int64(state.iters[0])
    if code == 1:
        return _INFEASIBLE, iterations
    if code != 0:
        return _FAILED, iterations
    return _answer(state, U, n, m), iterations


register_kernel(QuadprogState, quadprog_kernel)
