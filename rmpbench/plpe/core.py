"""The one compiled iteration core shared by the six methods (paper Algorithm 1).

    e(U) = U − P_Ω(U − (MU + q))                          (29)
    U ← U − ρ(U) Q e(U)   until ‖e(U)‖₂ ≤ tol             (21)

with U = [x; ς], q = [c; −rdot] and Ω = [lb; −ω1] ≤ U ≤ [ub; ω1] (eqs. (18)-(19)).
The loop allocates nothing: all vectors live in the workspace V, all factors in F
(see :mod:`rmpbench.plpe.blocks`). :func:`iteration` makes the loop for one (Q, ρ) rule,
so each method gets its own machine code from this one source.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.plpe.blocks import FACTOR_H_NOT_PD, FACTOR_OK, apply_M, factorize
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import MAX_ITER_CODE as _MAX_ITER
from rmpbench.status import SINGULAR_CODE as _SINGULAR
from rmpbench.status import SOLVED_CODE as _SOLVED


@njit(cache=True, forceinline=True, _nrt=False)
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


@njit(cache=True, forceinline=True, _nrt=False)
def dual_at_box(U, n, m, omega):
    """Whether a multiplier ς reached half the ω box (eq. (18)): Jx = rdot and the bounds
    admit no point, so the "solution" is the box's, not the QP's."""
    for r in range(m):
        if abs(U[n + r]) >= 0.5 * omega:
            return True
    return False


def iteration(rule):
    """The iteration of the method with (Q, ρ) rule ``rule`` (one of
    :data:`rmpbench.plpe.methods.RULES`), compiled with the rule inlined:
    ``iterate(state, qp, U, h_identity) -> (status, iterations, ‖e(U)‖₂ at exit)``.

    It runs from U (updated in place); state.F must hold the factors; ``state.trace``
    receives ‖e(U_k)‖₂ for k = 0, 1, … up to its length; ``h_identity`` (a constant where
    the caller can make it one) says H = I.
    """

    @njit(inline="always")
    def iterate(state, qp, U, h_identity):
        H = qp.H
        c = qp.c
        J = qp.J
        rdot = qp.rdot
        lb = qp.lb
        ub = qp.ub
        tol = state.tol
        max_iter = state.max_iter
        omega = state.omega
        F = state.F
        trace = state.trace
        n = H.shape[0]
        m = J.shape[0]
        V = state.V
        w = V[0]
        e = V[1]
        d = V[2]
        t1 = V[3]
        t2 = V[4]
        status = _MAX_ITER
        k = 0
        tol2 = tol * tol
        while True:
            ee = residual(H, J, c, rdot, lb, ub, omega, U, w, e, h_identity)
            if k < trace.shape[0]:
                trace[k] = np.sqrt(ee)
            if not np.isfinite(ee):
                status = _FAILED
                break
            if ee <= tol2:
                status = _SOLVED
                break
            if k >= max_iter:
                status = _MAX_ITER
                break
            rho = rule(H, J, n, m, F, e, ee, d, t1, t2, h_identity)
            if not (rho > 0.0 and np.isfinite(rho)):
                status = _FAILED
                break
            for i in range(n + m):
                U[i] -= rho * d[i]
            k += 1
        if status == _SOLVED and dual_at_box(U, n, m, omega):
            status = _INFEASIBLE
        return status, k, np.sqrt(ee)

    return iterate


@njit(cache=True, forceinline=True, _nrt=False)
def factor_status(H, J, F, col, rcond, h_identity, need_minv, need_ipm_inv):
    """Factorise for a method (see :func:`rmpbench.plpe.blocks.factorize`); returns
    SOLVED's value when the factors are ready, else FAILED (H not positive definite) or
    SINGULAR (S = J H⁻¹ Jᵀ singular or worse conditioned than ``rcond``)."""
    n = H.shape[0]
    m = J.shape[0]
    code = factorize(H, J, n, m, F, col, rcond, h_identity, need_minv, need_ipm_inv)
    if code == FACTOR_H_NOT_PD:
        return _FAILED
    if code != FACTOR_OK:
        return _SINGULAR
    return _SOLVED
