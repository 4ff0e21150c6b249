"""The m×m symmetric positive definite factorisation and solve of the Newton system.

Inline on a plain (m, m) array (the plpe kernels work on one matrix of a 3-D workspace and
are called, not inlined: for the 3×3 of the RMP QP, the call and the indexing cost more
than the arithmetic). The factor is lower triangular with the *reciprocals* of its pivots
on its diagonal, so that the solve multiplies. Nothing allocates.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, forceinline=True, _nrt=False)
def factor(M, m, rcond):
    """Overwrite the lower triangle of M[:m, :m] with its Cholesky factor (pivots
    inverted); False when a pivot ℓⱼⱼ² falls to or below ``rcond`` × the largest diagonal
    entry (singular, or too badly conditioned to trust), or the largest is not > 0."""
    if m == 0:
        return True
    scale = 0.0
    for i in range(m):
        if M[i, i] > scale:
            scale = M[i, i]
    if not scale > 0.0:
        return False
    for j in range(m):
        s = M[j, j]
        for p in range(j):
            s -= M[j, p] * M[j, p]
        if not s > rcond * scale:
            return False
        inv = 1.0 / np.sqrt(s)
        for i in range(j + 1, m):
            t = M[i, j]
            for p in range(j):
                t -= M[i, p] * M[j, p]
            M[i, j] = t * inv
        M[j, j] = inv
    return True


@njit(cache=True, forceinline=True, _nrt=False)
def solve(M, m, v):
    """v ← (L Lᵀ)⁻¹ v in place, L the factor of :func:`factor` in M."""
    for i in range(m):
        s = v[i]
        for p in range(i):
            s -= M[i, p] * v[p]
        v[i] = s * M[i, i]
    for i in range(m - 1, -1, -1):
        s = v[i]
        for p in range(i + 1, m):
            s -= M[p, i] * v[p]
        v[i] = s * M[i, i]


@njit(cache=True, forceinline=True, _nrt=False)
def solve3(m00, m10, m11, m20, m21, m22, rcond, v):
    """v ← −M⁻¹v for the symmetric 3×3 M (its lower triangle given) by its adjugate, one
    division and no square root; False, v untouched, when det M ≤ rcond × M₀₀M₁₁M₂₂ (for a
    positive definite M, det M / ∏Mᵢᵢ = ∏ⱼ (pivot ⱼ / Mⱼⱼ) ∈ (0, 1], Hadamard).

    Not backward stable in general; dual-newton's stopping test (F vanishing to rounding)
    is what makes its answers exact, and a solve that falls short costs one more step.
    """
    c00 = m11 * m22 - m21 * m21
    c01 = m20 * m21 - m10 * m22
    c02 = m10 * m21 - m20 * m11
    det = m00 * c00 + m10 * c01 + m20 * c02
    if not (m00 > 0.0 and m11 > 0.0 and m22 > 0.0 and det > rcond * (m00 * m11 * m22)):
        return False
    c11 = m00 * m22 - m20 * m20
    c12 = m10 * m20 - m00 * m21
    c22 = m00 * m11 - m10 * m10
    s = -1.0 / det
    f0 = v[0]
    f1 = v[1]
    f2 = v[2]
    v[0] = s * (c00 * f0 + c01 * f1 + c02 * f2)
    v[1] = s * (c01 * f0 + c11 * f1 + c12 * f2)
    v[2] = s * (c02 * f0 + c12 * f1 + c22 * f2)
    return True


@njit(cache=True, forceinline=True, _nrt=False)
def pivoted_solve(M, m, perm, tol, v, z):
    """v ← Δ, a basic solution of M Δ = −v, for a symmetric positive semidefinite M (full
    storage, overwritten) by LDLᵀ with complete symmetric pivoting, stopped where the
    largest remaining pivot is ≤ ``tol`` × the largest diagonal entry: the directions it
    drops (a null space of M, rounding included) get no step. ``perm`` (m,) int64 and
    ``z`` (m,) are scratch. Returns the rank kept."""
    scale = 0.0
    for i in range(m):
        perm[i] = i
        if M[i, i] > scale:
            scale = M[i, i]
    k = 0
    for j in range(m):
        p = j
        best = M[j, j]
        for i in range(j + 1, m):
            if M[i, i] > best:
                best = M[i, i]
                p = i
        if not (scale > 0.0 and best > tol * scale):
            break
        if p != j:
            for q in range(m):
                t = M[j, q]
                M[j, q] = M[p, q]
                M[p, q] = t
            for q in range(m):
                t = M[q, j]
                M[q, j] = M[q, p]
                M[q, p] = t
            i_j = perm[j]
            perm[j] = perm[p]
            perm[p] = i_j
        d = M[j, j]
        for i in range(j + 1, m):
            M[i, j] /= d
        for i in range(j + 1, m):
            for q in range(j + 1, m):
                M[i, q] -= M[i, j] * M[q, j] * d
        k += 1
    # P M Pᵀ = L D Lᵀ on the kept rank: L D Lᵀ z = −P v there, z = 0 beyond, Δ = Pᵀ z
    for i in range(m):
        z[i] = -v[perm[i]]
    for i in range(k):
        s = z[i]
        for q in range(i):
            s -= M[i, q] * z[q]
        z[i] = s
    for i in range(k):
        z[i] /= M[i, i]
    for i in range(k - 1, -1, -1):
        s = z[i]
        for q in range(i + 1, k):
            s -= M[q, i] * z[q]
        z[i] = s
    for i in range(k, m):
        z[i] = 0.0
    for i in range(m):
        v[perm[i]] = z[i]
    return k
