"""The kernel of dual-newton (the compiled-tier contract of
:mod:`rmpbench.compiled.kernels`): the checks around the Newton iteration of
:mod:`rmpbench.structured.newton`, registered for its state class when this module is
imported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME, register_kernel
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import NOT_APPLICABLE_CODE as _NOT_APPLICABLE
from rmpbench.status import SOLVED_CODE as _SOLVED
from rmpbench.structured.newton import iterate
from rmpbench.structured.state import (
    COUNT_INFEASIBLE,
    COUNT_LINE_SEARCHES,
    COUNT_OTHER,
    COUNT_REGULARIZED,
    COUNT_SOLVED,
    COUNT_SOLVES,
    COUNT_STEPS,
    INFO_LINE_SEARCHES,
    INFO_REGULARIZED,
    DualNewtonState,
)


@njit(cache=True, forceinline=True, _nrt=False)
def read_diagonal(state, qp):
    """state.h, state.hinv ← the diagonal of qp.H and its reciprocal; False, writing
    nothing, when qp.H has an entry off its diagonal or a diagonal entry that is not > 0."""
    H = qp.H
    n = H.shape[0]
    for i in range(n):
        for j in range(n):
            if i != j and H[i, j] != 0.0:
                return False
        if not H[i, i] > 0.0:
            return False
    for i in range(n):
        state.h[i] = H[i, i]
        state.hinv[i] = 1.0 / H[i, i]
    return True


@njit(cache=True, forceinline=True, _nrt=False)
def start(state, U):
    """Y[0] ← the multipliers ς of U (warm, where finite) or 0 (cold)."""
    m = state.Y.shape[1]
    n = U.shape[0] - m
    for r in range(m):
        y = U[n + r] if state.warm else 0.0
        state.Y[0, r] = y if np.isfinite(y) else 0.0


@njit(cache=True, forceinline=True, _nrt=False)
def kkt_holds(state, qp, b):
    """(x, y) = (X[b], Y[b]) finite, x in the box, and z = Hx + c − Jᵀy = hx − a zero on the
    free variables, ≥ 0 at a lower bound, ≤ 0 at an upper one, to rounding (eqs. (15)-(16)
    and complementarity)."""
    lb = qp.lb
    ub = qp.ub
    tol = state.rounding
    for i in range(state.X.shape[1]):
        x = state.X[b, i]
        if not (lb[i] <= x <= ub[i]):
            return False
        a = state.A[b, i]
        hx = state.h[i] * x
        z = hx - a
        slack = tol * (abs(hx) + abs(a))
        if lb[i] < x < ub[i]:
            if not abs(z) <= slack:
                return False
        elif lb[i] < ub[i]:
            if x == lb[i] and not z >= -slack:
                return False
            if x == ub[i] and not z <= slack:
                return False
    for r in range(state.Y.shape[1]):
        if not np.isfinite(state.Y[b, r]):
            return False
    return True


@njit(cache=True, forceinline=True, _nrt=False)
def record(state, status, steps, searches, regularized, residual):
    """state.info and the cumulative state.counts of one solve."""
    state.info[INFO_RESIDUAL] = residual
    state.info[INFO_SOLVE_TIME] = np.nan
    state.info[INFO_LINE_SEARCHES] = searches
    state.info[INFO_REGULARIZED] = regularized
    counts = state.counts
    counts[COUNT_SOLVES] += 1
    counts[COUNT_STEPS] += steps
    counts[COUNT_LINE_SEARCHES] += searches
    counts[COUNT_REGULARIZED] += regularized
    if status == _SOLVED:
        counts[COUNT_SOLVED] += 1
    elif status == _INFEASIBLE:
        counts[COUNT_INFEASIBLE] += 1
    else:
        counts[COUNT_OTHER] += 1


@njit(inline="always")
def dual_newton_kernel(state, qp, U):
    """The kernel: for H = I (``state.read_h`` False: H is never read) or for a diagonal H
    read from each QP (NOT_APPLICABLE, touching nothing, for a dense H)."""
    n = state.X.shape[1]
    m = state.Y.shape[1]
    if qp.c.shape[0] != n or qp.rdot.shape[0] != m or U.shape[0] != n + m:
        return np.int64(_FAILED), np.int64(0)
    if state.read_h and not read_diagonal(state, qp):
        state.info[INFO_RESIDUAL] = np.nan
        return np.int64(_NOT_APPLICABLE), np.int64(0)
    start(state, U)
    status, steps, b, searches, regularized, residual = iterate(state, qp)
    if status == _SOLVED and not kkt_holds(state, qp, b):
        status = _FAILED
    if status == _SOLVED:
        for i in range(n):
            U[i] = state.X[b, i]
        for r in range(m):
            U[n + r] = state.Y[b, r]
    record(state, status, steps, searches, regularized, residual)
    return np.int64(status), np.int64(steps)


register_kernel(DualNewtonState, dual_newton_kernel)
