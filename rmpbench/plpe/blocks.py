"""Products and solves with M = [[H, −Jᵀ], [J, 0]] (eq. (19)) through its blocks.

Nothing here forms M or an (n+m)×(n+m) inverse. With S = J H⁻¹ Jᵀ and K = I + J (I+H)⁻¹ Jᵀ
(both m×m, symmetric positive definite when J has full row rank):

    M⁻¹ [r₁; r₂]     = [H⁻¹ r₁ + H⁻¹Jᵀ b;     b],  b = S⁻¹ (r₂ − J H⁻¹ r₁)
    (I+M)⁻¹ [r₁; r₂] = [(I+H)⁻¹ r₁ + (I+H)⁻¹Jᵀ b; b],  b = K⁻¹ (r₂ − J (I+H)⁻¹ r₁)

For H = I (the RMP scheme, eq. (11)) ``h_identity`` skips every product and solve with H:
H⁻¹ = I, (I+H)⁻¹ = I/2, S = JJᵀ, K = I + JJᵀ/2.

The factor workspace F has shape (6, N, N), N = n + m:
F[0] = chol(H), F[1] = S⁻¹ (m×m), F[2] = chol(I+H), F[3] = K⁻¹ (m×m), F[4] = H⁻¹Jᵀ (n×m),
F[5] = (I+H)⁻¹Jᵀ (n×m); Cholesky factors keep reciprocal pivots (see
:mod:`rmpbench.plpe.linalg`). S⁻¹ and K⁻¹ are formed explicitly from their Cholesky factors
(S only after its conditioning check), so that each iteration applies them as one small
matrix-vector product.
tests/test_plpe.py checks every operator against the dense forms.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.plpe.linalg import cholesky_inplace, cholesky_solve, invert_inplace

#: Number of matrices in the factor workspace and of vectors in the vector workspace.
N_FACTORS = 6
N_VECTORS = 5

#: Return codes of :func:`factorize`.
FACTOR_OK = 0
FACTOR_H_NOT_PD = 1
FACTOR_S_SINGULAR = 2


def workspace(n: int, m: int) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Allocate the factor workspace F (6, N, N) and the vector workspace V, a tuple of five
    separate (N,) arrays (separate arrays, not rows of one: a row view costs a numba call as
    much as a short product), N = n + m."""
    N = n + m
    return np.zeros((N_FACTORS, N, N)), tuple(np.zeros(N) for _ in range(N_VECTORS))


@njit(cache=True, forceinline=True, _nrt=False)
def _apply_signed(H, J, n, m, u, out, h_identity, sign):
    """out = [H u₁ − sign·Jᵀ u₂; sign·J u₁]: M u for sign = 1, Mᵀ u for sign = −1."""
    for i in range(n):
        if h_identity:
            s = u[i]
        else:
            s = 0.0
            for j in range(n):
                s += H[i, j] * u[j]
        for r in range(m):
            s -= sign * J[r, i] * u[n + r]
        out[i] = s
    for r in range(m):
        s = 0.0
        for j in range(n):
            s += J[r, j] * u[j]
        out[n + r] = sign * s


@njit(cache=True, forceinline=True, _nrt=False)
def apply_M(H, J, n, m, u, out, h_identity):
    """out = M u = [H u₁ − Jᵀ u₂; J u₁] (eq. (19))."""
    _apply_signed(H, J, n, m, u, out, h_identity, 1.0)


@njit(cache=True, forceinline=True, _nrt=False)
def apply_MT(H, J, n, m, u, out, h_identity):
    """out = Mᵀ u = [H u₁ + Jᵀ u₂; −J u₁] (H symmetric)."""
    _apply_signed(H, J, n, m, u, out, h_identity, -1.0)


@njit(cache=True)
def _gram(J, n, m, F, src, alpha, dst):
    """F[dst, :m, :m] = alpha·I + J F[src, :n, :m]  (F[src] holds A⁻¹Jᵀ)."""
    for a in range(m):
        for b in range(m):
            s = 0.0
            for i in range(n):
                s += J[a, i] * F[src, i, b]
            F[dst, a, b] = s
        F[dst, a, a] += alpha


@njit(cache=True)
def factorize(H, J, n, m, F, col, rcond, h_identity, need_minv=True, need_ipm_inv=True):
    """Fill the factor workspace F for H and J (``col`` is a scratch vector of length n+m).

    Only the factors of M⁻¹ (``need_minv``) and of (I+M)⁻¹ (``need_ipm_inv``) asked for are
    computed. Returns FACTOR_OK, FACTOR_H_NOT_PD when H has no Cholesky factor, or
    FACTOR_S_SINGULAR when S = J H⁻¹ Jᵀ is singular or worse conditioned than ``rcond``
    allows (J rank-deficient); (I+M)⁻¹ is always available, since K = I + J (I+H)⁻¹ Jᵀ is
    positive definite.
    """
    # the slots of F as int64, not literal ints: a literal compiles each helper once per slot
    f0, f1, f2, f3 = np.int64(0), np.int64(1), np.int64(2), np.int64(3)
    f4, f5 = np.int64(4), np.int64(5)
    if h_identity:
        for r in range(m):
            for i in range(n):
                F[4, i, r] = J[r, i]
                F[5, i, r] = 0.5 * J[r, i]
    else:
        for i in range(n):
            for j in range(n):
                F[0, i, j] = H[i, j]
                F[2, i, j] = H[i, j]
            F[2, i, i] += 1.0
        if not cholesky_inplace(F, f0, n, rcond):
            return FACTOR_H_NOT_PD
        cholesky_inplace(F, f2, n, 0.0)
        for r in range(m):
            for i in range(n):
                col[i] = J[r, i]
            cholesky_solve(F, 0, n, col, col, 0)
            for i in range(n):
                F[4, i, r] = col[i]
            for i in range(n):
                col[i] = J[r, i]
            cholesky_solve(F, 2, n, col, col, 0)
            for i in range(n):
                F[5, i, r] = col[i]
    if need_ipm_inv:
        # K = I + J (I+H)⁻¹ Jᵀ (always positive definite) and its inverse into F[3]
        _gram(J, n, m, F, f5, 1.0, f3)
        cholesky_inplace(F, f3, m, 0.0)
        invert_inplace(F, f3, m, col)
    if not need_minv:
        return FACTOR_OK
    # S = J H⁻¹ Jᵀ and its inverse into F[1]
    _gram(J, n, m, F, f4, 0.0, f1)
    if not cholesky_inplace(F, f1, m, rcond):
        return FACTOR_S_SINGULAR
    invert_inplace(F, f1, m, col)
    return FACTOR_OK


@njit(cache=True, forceinline=True, _nrt=False)
def _block_solve(J, n, m, F, ia, ib, ic, r, out, tmp, a_scale):
    """out = [A⁻¹ r₁ + A⁻¹Jᵀ b; b], b = B⁻¹ (r₂ − J A⁻¹ r₁); ``tmp`` is scratch.

    F[ia] = chol(A), F[ib] = A⁻¹Jᵀ, F[ic] = B⁻¹, read by index (a view per call would cost
    more than the products). With ``a_scale`` > 0, A = I / a_scale is known
    (A⁻¹ r₁ = a_scale·r₁) and chol(A) is unused.
    """
    if a_scale > 0.0:
        for i in range(n):
            tmp[i] = a_scale * r[i]
    else:
        cholesky_solve(F, ia, n, r, tmp, 0)
    for a in range(m):
        s = r[n + a]
        for i in range(n):
            s -= J[a, i] * tmp[i]
        out[a] = s  # v = r₂ − J A⁻¹ r₁, parked in out[:m]
    for a in range(m):
        s = 0.0
        for b in range(m):
            s += F[ic, a, b] * out[b]
        out[n + a] = s
    for i in range(n):
        s = tmp[i]
        for a in range(m):
            s += F[ib, i, a] * out[n + a]
        out[i] = s


@njit(cache=True, forceinline=True, _nrt=False)
def apply_Minv(J, n, m, F, r, out, tmp, h_identity):
    """out = M⁻¹ r through the Schur complement S = J H⁻¹ Jᵀ (F: the factor workspace)."""
    _block_solve(J, n, m, F, 0, 4, 1, r, out, tmp, 1.0 if h_identity else 0.0)


@njit(cache=True, forceinline=True, _nrt=False)
def apply_IpM_inv(J, n, m, F, r, out, tmp, h_identity):
    """out = (I + M)⁻¹ r through the Schur complement K = I + J (I+H)⁻¹ Jᵀ."""
    _block_solve(J, n, m, F, 2, 5, 3, r, out, tmp, 0.5 if h_identity else 0.0)
