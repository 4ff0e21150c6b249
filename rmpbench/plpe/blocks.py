"""Products and solves with M = [[H, −Jᵀ], [J, 0]] (eq. (19)) through its blocks.

Nothing here forms M or an (n+m)×(n+m) inverse. With S = J H⁻¹ Jᵀ and K = I + J (I+H)⁻¹ Jᵀ
(both m×m, symmetric positive definite when J has full row rank):

    M⁻¹ [r₁; r₂]     = [H⁻¹ r₁ + H⁻¹Jᵀ b;     b],  b = S⁻¹ (r₂ − J H⁻¹ r₁)
    (I+M)⁻¹ [r₁; r₂] = [(I+H)⁻¹ r₁ + (I+H)⁻¹Jᵀ b; b],  b = K⁻¹ (r₂ − J (I+H)⁻¹ r₁)

The factor workspace F has shape (6, N, N), N = n + m:
F[0] = chol(H), F[1] = chol(S), F[2] = chol(I+H), F[3] = chol(K), F[4] = H⁻¹Jᵀ (n×m),
F[5] = (I+H)⁻¹Jᵀ (n×m). tests/test_plpe.py checks every operator against the dense forms.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.plpe.linalg import cholesky_into, cholesky_solve

#: Number of matrices in the factor workspace and of vectors in the vector workspace.
N_FACTORS = 6
N_VECTORS = 8

#: Return codes of :func:`factorize`.
FACTOR_OK = 0
FACTOR_H_NOT_PD = 1
FACTOR_S_SINGULAR = 2


def workspace(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Allocate the factor workspace F (6, N, N) and vector workspace V (8, N), N = n + m."""
    N = n + m
    return np.zeros((N_FACTORS, N, N)), np.zeros((N_VECTORS, N))


@njit(cache=True)
def apply_M(H, J, n, m, u, out):
    """out = M u = [H u₁ − Jᵀ u₂; J u₁] (eq. (19))."""
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += H[i, j] * u[j]
        for r in range(m):
            s -= J[r, i] * u[n + r]
        out[i] = s
    for r in range(m):
        s = 0.0
        for j in range(n):
            s += J[r, j] * u[j]
        out[n + r] = s


@njit(cache=True)
def apply_MT(H, J, n, m, u, out):
    """out = Mᵀ u = [H u₁ + Jᵀ u₂; −J u₁] (H symmetric)."""
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += H[i, j] * u[j]
        for r in range(m):
            s += J[r, i] * u[n + r]
        out[i] = s
    for r in range(m):
        s = 0.0
        for j in range(n):
            s += J[r, j] * u[j]
        out[n + r] = -s


@njit(cache=True)
def factorize(H, J, n, m, F, V, rcond):
    """Fill the factor workspace F for H and J.

    ``V`` (its first two rows) is scratch. Returns FACTOR_OK, FACTOR_H_NOT_PD when H has no
    Cholesky factor, or FACTOR_S_SINGULAR when S = J H⁻¹ Jᵀ is singular or worse conditioned
    than ``rcond`` allows (J rank-deficient); (I+M)⁻¹ is always available then.
    """
    # chol(H) and H⁻¹Jᵀ
    if not cholesky_into(H, n, F[0], rcond):
        return FACTOR_H_NOT_PD
    col = V[0]
    for r in range(m):
        for i in range(n):
            col[i] = J[r, i]
        cholesky_solve(F[0], n, col, col)
        for i in range(n):
            F[4][i, r] = col[i]
    # I + H, its Cholesky factor and (I+H)⁻¹Jᵀ; F[2] first holds I + H, then its factor.
    tmp = F[3]
    for i in range(n):
        for j in range(n):
            tmp[i, j] = H[i, j]
        tmp[i, i] += 1.0
    cholesky_into(tmp, n, F[2], 0.0)
    for r in range(m):
        for i in range(n):
            col[i] = J[r, i]
        cholesky_solve(F[2], n, col, col)
        for i in range(n):
            F[5][i, r] = col[i]
    # K = I + J (I+H)⁻¹ Jᵀ, always positive definite; build it in F[1], factor into F[3].
    Kmat = F[1]
    for a in range(m):
        for b in range(m):
            s = 0.0
            for i in range(n):
                s += J[a, i] * F[5][i, b]
            Kmat[a, b] = s
        Kmat[a, a] += 1.0
    cholesky_into(Kmat, m, tmp, 0.0)
    # S = J H⁻¹ Jᵀ into F[1] (overwriting K, whose factor is already in F[3]).
    S = F[1]
    for a in range(m):
        for b in range(m):
            s = 0.0
            for i in range(n):
                s += J[a, i] * F[4][i, b]
            S[a, b] = s
    # chol(S) is written in place: cholesky_into reads A[i, j] for i >= j only before
    # overwriting L[i, j], so the lower triangle may be shared.
    if not cholesky_into(S, m, S, rcond):
        return FACTOR_S_SINGULAR
    return FACTOR_OK


@njit(cache=True)
def _block_solve(J, n, m, L_A, AiJt, L_B, r, out, tmp):
    """out = [A⁻¹ r₁ + A⁻¹Jᵀ b; b], b = B⁻¹ (r₂ − J A⁻¹ r₁); ``tmp`` is scratch."""
    cholesky_solve(L_A, n, r, tmp)
    for a in range(m):
        s = r[n + a]
        for i in range(n):
            s -= J[a, i] * tmp[i]
        out[n + a] = s
    # solve in place on the dual block
    for a in range(m):
        s = out[n + a]
        for p in range(a):
            s -= L_B[a, p] * out[n + p]
        out[n + a] = s / L_B[a, a]
    for a in range(m - 1, -1, -1):
        s = out[n + a]
        for p in range(a + 1, m):
            s -= L_B[p, a] * out[n + p]
        out[n + a] = s / L_B[a, a]
    for i in range(n):
        s = tmp[i]
        for a in range(m):
            s += AiJt[i, a] * out[n + a]
        out[i] = s


@njit(cache=True)
def apply_Minv(J, n, m, F, r, out, tmp):
    """out = M⁻¹ r through the Schur complement S = J H⁻¹ Jᵀ."""
    _block_solve(J, n, m, F[0], F[4], F[1], r, out, tmp)


@njit(cache=True)
def apply_IpM_inv(J, n, m, F, r, out, tmp):
    """out = (I + M)⁻¹ r through the Schur complement K = I + J (I+H)⁻¹ Jᵀ."""
    _block_solve(J, n, m, F[2], F[5], F[3], r, out, tmp)
