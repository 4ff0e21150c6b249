"""Small dense linear-algebra kernels for the compiled PLPE core.

The kernels work in place on the leading block of one matrix ``F[idx]`` of a preallocated
(k, N, N) float64 workspace, addressed by index rather than through a view: in numba a view
costs about as much as the few dozen flops these kernels do. A Cholesky factor keeps the
*reciprocals* of its pivots on its diagonal, so that solves multiply instead of divide.
Nothing here allocates. They are tested against numpy in tests/test_plpe.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def cholesky_inplace(F, idx, k, rcond) -> bool:
    """Overwrite the leading k×k block of F[idx] by its lower Cholesky factor, pivots inverted.

    F[idx, j, j] becomes 1/ℓⱼⱼ, below the diagonal ℓᵢⱼ, above it zeros. Returns False when a
    pivot ℓⱼⱼ² falls to or below ``rcond`` times the largest diagonal entry: the matrix is
    singular or so badly conditioned that its solves are not to be trusted (the pivot ratio
    is a cheap lower bound on 1/cond).
    """
    if k == 0:
        return True
    scale = 0.0
    for i in range(k):
        if F[idx, i, i] > scale:
            scale = F[idx, i, i]
    if not scale > 0.0:
        return False
    for j in range(k):
        s = F[idx, j, j]
        for p in range(j):
            s -= F[idx, j, p] * F[idx, j, p]
        if not s > rcond * scale:
            return False
        inv = 1.0 / np.sqrt(s)
        for i in range(j + 1, k):
            t = F[idx, i, j]
            for p in range(j):
                t -= F[idx, i, p] * F[idx, j, p]
            F[idx, i, j] = t * inv
        F[idx, j, j] = inv
        for i in range(j):
            F[idx, i, j] = 0.0
    return True


@njit(cache=True, forceinline=True, _nrt=False)
def cholesky_solve(F, idx, k, b, out, offset) -> None:
    """Solve (L Lᵀ) y = b[offset:offset+k] into out[offset:offset+k], L = F[idx] (a factor
    from :func:`cholesky_inplace`); ``out`` may be ``b``."""
    for i in range(k):
        s = b[offset + i]
        for p in range(i):
            s -= F[idx, i, p] * out[offset + p]
        out[offset + i] = s * F[idx, i, i]
    for i in range(k - 1, -1, -1):
        s = out[offset + i]
        for p in range(i + 1, k):
            s -= F[idx, p, i] * out[offset + p]
        out[offset + i] = s * F[idx, i, i]


@njit(cache=True)
def invert_inplace(F, idx, m, col) -> None:
    """Overwrite a Cholesky factor F[idx, :m, :m] with the inverse (L Lᵀ)⁻¹ of its matrix.

    The inverse's columns are built in rows m..2m−1 of F[idx] (free when F[idx] has ≥ 2m
    rows), then copied up; ``col`` is a scratch vector of length ≥ m.
    """
    for j in range(m):
        for i in range(m):
            col[i] = 1.0 if i == j else 0.0
        cholesky_solve(F, idx, m, col, col, 0)
        for i in range(m):
            F[idx, m + i, j] = col[i]
    for i in range(m):
        for j in range(m):
            F[idx, i, j] = F[idx, m + i, j]


@njit(cache=True, forceinline=True, _nrt=False)
def dot(a, b, k) -> float:
    """aᵀb over the first k entries."""
    s = 0.0
    for i in range(k):
        s += a[i] * b[i]
    return s
