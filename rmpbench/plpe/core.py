"""The one compiled iteration core shared by the six methods (paper Algorithm 1).

    e(U) = U − P_Ω(U − (MU + q))                          (29)
    U ← U − ρ(U) Q e(U)   until ‖e(U)‖₂ ≤ tol             (21)

with U = [x; ς], q = [c; −rdot] and Ω = [lb; −ω1] ≤ U ≤ [ub; ω1] (eqs. (18)-(19)).
The loop allocates nothing: all vectors live in the workspace V, all factors in F
(see :mod:`rmpbench.plpe.blocks`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.plpe.blocks import FACTOR_H_NOT_PD, FACTOR_OK, apply_M, factorize
from rmpbench.plpe.methods import M4, needs_inverse, step_rule

#: Status codes returned by compiled code, indices into rmpbench.problem.STATUSES.
ST_SOLVED, ST_MAX_ITER, ST_INFEASIBLE, ST_SINGULAR, ST_FAILED = range(5)


@njit(cache=True, inline="always")
def residual(H, J, c, rdot, lb, ub, omega, U, w, e, h_identity):
    """Write e(U) (eq. (29)) into ``e`` (``w`` is scratch) and return ‖e(U)‖₂²."""
    n = H.shape[0]
    m = J.shape[0]
    apply_M(H, J, n, m, U, w, h_identity)
    ee = 0.0
    for i in range(n):
        g = U[i] - (w[i] + c[i])
        p = min(max(g, lb[i]), ub[i])
        e[i] = U[i] - p
        ee += e[i] * e[i]
    for r in range(m):
        i = n + r
        g = U[i] - (w[i] - rdot[r])
        p = min(max(g, -omega), omega)
        e[i] = U[i] - p
        ee += e[i] * e[i]
    return ee


@njit(cache=True, inline="always")
def iterate(method, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, F, V, trace, h_identity):
    """Run the iteration from U (updated in place); F must hold the factors of H and J.

    ``method`` is compiled in as a constant (numba.literally): each method gets its own
    machine code from this one source, with the other five rules pruned away.
    ``trace`` receives ‖e(U_k)‖₂ for k = 0, 1, … up to its length (pass an empty array to
    skip); ``h_identity`` says H = I. Returns (status code, iterations, ‖e(U)‖₂ at exit).
    """
    n = H.shape[0]
    m = J.shape[0]
    N = n + m
    w, e, d, t1, t2 = V
    status = ST_MAX_ITER
    k = 0
    res = np.inf
    tol2 = tol * tol
    while True:
        ee = residual(H, J, c, rdot, lb, ub, omega, U, w, e, h_identity)
        if k < trace.shape[0]:
            trace[k] = np.sqrt(ee)
        if not np.isfinite(ee):
            status = ST_FAILED
            break
        if ee <= tol2:
            status = ST_SOLVED
            break
        if k >= max_iter:
            status = ST_MAX_ITER
            break
        rho = step_rule(method, H, J, n, m, F, e, ee, d, t1, t2, h_identity)
        if not (rho > 0.0 and np.isfinite(rho)):
            status = ST_FAILED
            break
        for i in range(N):
            U[i] -= rho * d[i]
        k += 1
    res = np.sqrt(ee)
    if status == ST_SOLVED:
        for r in range(m):
            if abs(U[n + r]) >= 0.5 * omega:
                status = ST_INFEASIBLE
    return status, k, res


@njit(cache=True, inline="always")
def solve_into(
    method, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, rcond, F, V, trace, h_identity
):
    """Factorise, then iterate from U (updated in place). Returns (status, iterations, ‖e‖₂).

    A method that needs M⁻¹ returns ST_SINGULAR when S = J H⁻¹ Jᵀ is singular or worse
    conditioned than ``rcond`` (J rank-deficient); U is then left unchanged.
    """
    n = H.shape[0]
    m = J.shape[0]
    code = factorize(H, J, n, m, F, V[0], rcond, h_identity, needs_inverse(method), method == M4)
    if code == FACTOR_H_NOT_PD:
        return ST_FAILED, 0, np.inf
    if code != FACTOR_OK:
        return ST_SINGULAR, 0, np.inf
    return iterate(method, H, J, c, rdot, lb, ub, U, tol, max_iter, omega, F, V, trace, h_identity)
