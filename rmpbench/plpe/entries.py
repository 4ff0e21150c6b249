"""Compiled entry points, one per method, for calls from Python.

The core compiles each method as a constant (numba.literally). A call from Python with the
method as a plain int would go through numba's slower literal re-dispatch on every call, so
each method has a one-line entry here that passes its code as a compile-time constant.
"""

from __future__ import annotations

from numba import njit

from rmpbench.plpe.core import solve_into
from rmpbench.plpe.methods import E47, LVI94, M3, M4, M5, M6


@njit(cache=True)
def solve_94lvi(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for 94LVI (eq. (22))."""
    return solve_into(
        LVI94, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


@njit(cache=True)
def solve_e47(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for E47 (eq. (23))."""
    return solve_into(
        E47, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


@njit(cache=True)
def solve_m3(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for M3 (eq. (24))."""
    return solve_into(
        M3, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


@njit(cache=True)
def solve_m4(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for M4 (eq. (25))."""
    return solve_into(
        M4, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


@njit(cache=True)
def solve_m5(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for M5 (eq. (26))."""
    return solve_into(
        M5, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


@njit(cache=True)
def solve_m6(H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity):
    """solve_into for M6 (eq. (27))."""
    return solve_into(
        M6, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
    )


#: method code → its entry point.
ENTRIES = (solve_94lvi, solve_e47, solve_m3, solve_m4, solve_m5, solve_m6)
