"""A stream of independent QPs solved in compiled code: warm-started in sequence, or cold in
parallel over the available threads (numba ``prange``).

Problems are given as stacked arrays in qpsolvers' field names (P, q, A, b, lb, ub), as in
:class:`rmpbench.simulate.SubproblemStream`. As in :mod:`rmpbench.plpe.entries`, each method
has a one-line entry that passes its code to the shared implementation as a constant.
"""

from __future__ import annotations

import numpy as np
from numba import get_num_threads, njit, prange

from rmpbench.plpe.core import solve_into
from rmpbench.plpe.methods import E47, LVI94, M3, M4, M5, M6


@njit(cache=True, inline="always")
def _one(method, P, q, A, b, lb, ub, k, U, tol, max_iter, omega, rcond, F, V, h_identity):
    trace = np.zeros(0)
    return solve_into(
        method,
        P[k],
        A[k],
        q[k],
        b[k],
        lb[k],
        ub[k],
        U,
        tol,
        max_iter,
        omega,
        rcond,
        F,
        V,
        trace,
        h_identity,
    )


@njit(cache=True, inline="always")
def _sequential(method, args):
    """Solve problem k from problem k−1's answer (the first from U_out[0] as given)."""
    P, q, A, b, lb, ub, tol, max_iter, omega, rcond, h_identity, U_out, status, iters = args
    K, n = q.shape
    m = b.shape[1]
    F = np.zeros((6, n + m, n + m))
    V = (np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m))
    U = np.zeros(n + m)
    for i in range(n + m):
        U[i] = U_out[0, i]
    for k in range(K):
        st, it, _ = _one(
            method, P, q, A, b, lb, ub, k, U, tol, max_iter, omega, rcond, F, V, h_identity
        )
        status[k] = st
        iters[k] = it
        for i in range(n + m):
            U_out[k, i] = U[i]


# numba cannot cache parallel (parfor) functions: they compile in each process.
@njit(parallel=True)
def _parallel(method, args):
    """Solve every problem from its own U_out[k] (cold when zero), threads over chunks."""
    P, q, A, b, lb, ub, tol, max_iter, omega, rcond, h_identity, U_out, status, iters = args
    K, n = q.shape
    m = b.shape[1]
    chunks = get_num_threads()
    for c in prange(chunks):
        F = np.zeros((6, n + m, n + m))
        V = (np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m))
        U = np.zeros(n + m)
        for k in range(c * K // chunks, (c + 1) * K // chunks):
            for i in range(n + m):
                U[i] = U_out[k, i]
            st, it, _ = _one(
                method, P, q, A, b, lb, ub, k, U, tol, max_iter, omega, rcond, F, V, h_identity
            )
            status[k] = st
            iters[k] = it
            for i in range(n + m):
                U_out[k, i] = U[i]


@njit(cache=True)
def _seq_94lvi(args):
    _sequential(LVI94, args)


@njit(cache=True)
def _seq_e47(args):
    _sequential(E47, args)


@njit(cache=True)
def _seq_m3(args):
    _sequential(M3, args)


@njit(cache=True)
def _seq_m4(args):
    _sequential(M4, args)


@njit(cache=True)
def _seq_m5(args):
    _sequential(M5, args)


@njit(cache=True)
def _seq_m6(args):
    _sequential(M6, args)


@njit
def _par_94lvi(args):
    _parallel(LVI94, args)


@njit
def _par_e47(args):
    _parallel(E47, args)


@njit
def _par_m3(args):
    _parallel(M3, args)


@njit
def _par_m4(args):
    _parallel(M4, args)


@njit
def _par_m5(args):
    _parallel(M5, args)


@njit
def _par_m6(args):
    _parallel(M6, args)


_SEQUENTIAL = (_seq_94lvi, _seq_e47, _seq_m3, _seq_m4, _seq_m5, _seq_m6)
_PARALLEL = (_par_94lvi, _par_e47, _par_m3, _par_m4, _par_m5, _par_m6)


def solve_stream(
    method: int,
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    settings: dict,
    *,
    warm: bool,
    U0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve a stack of QPs with PLPE method code ``method`` under ``settings`` (tol, max_iter,
    omega, rcond). ``warm``: in sequence, each from the previous answer; else cold (from U0 or
    zero) and in parallel. Returns (U (K, n+m), status codes (K,), iterations (K,))."""
    K, n = q.shape
    m = b.shape[1]
    U = np.zeros((K, n + m)) if U0 is None else np.array(U0, dtype=np.float64)
    status = np.zeros(K, dtype=np.int64)
    iters = np.zeros(K, dtype=np.int64)
    h_identity = bool(np.all(P == np.eye(n)))
    args = (
        np.ascontiguousarray(P),
        q,
        A,
        b,
        lb,
        ub,
        float(settings["tol"]),
        int(settings["max_iter"]),
        float(settings["omega"]),
        float(settings["rcond"]),
        h_identity,
        U,
        status,
        iters,
    )
    (_SEQUENTIAL if warm else _PARALLEL)[method](args)
    return U, status, iters
