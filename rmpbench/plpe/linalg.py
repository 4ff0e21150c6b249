"""Small dense linear-algebra kernels for the compiled PLPE core.

Each kernel works in place on the leading block of a preallocated float64 array, so the
iteration loop allocates nothing. They are tested against numpy in tests/test_plpe.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def cholesky_into(A: np.ndarray, k: int, L: np.ndarray, rcond: float) -> bool:
    """Lower Cholesky factor of the leading k×k block of A, written into L[:k, :k].

    Returns False when a pivot falls to or below ``rcond`` times the largest diagonal entry
    of A, i.e. A is singular or so badly conditioned that its solves are not to be trusted
    (the ratio of smallest to largest pivot is a cheap lower bound on 1/cond(A)).
    """
    scale = 0.0
    for i in range(k):
        if A[i, i] > scale:
            scale = A[i, i]
    if k == 0:
        return True
    if not scale > 0.0:
        return False
    for j in range(k):
        s = A[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > rcond * scale:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, k):
            t = A[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def cholesky_solve(L: np.ndarray, k: int, b: np.ndarray, out: np.ndarray) -> None:
    """Solve (L Lᵀ) y = b[:k] into out[:k]; ``out`` may be ``b``."""
    for i in range(k):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * out[p]
        out[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = out[i]
        for p in range(i + 1, k):
            s -= L[p, i] * out[p]
        out[i] = s / L[i, i]


@njit(cache=True)
def dot(a: np.ndarray, b: np.ndarray, k: int) -> float:
    """aᵀb over the first k entries."""
    s = 0.0
    for i in range(k):
        s += a[i] * b[i]
    return s
