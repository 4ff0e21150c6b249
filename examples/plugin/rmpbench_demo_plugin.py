"""A plug-in package for rmpbench: two solvers that enter its compiled tier from outside.

- ``dual-newton-c``: the C solver of ``examples/c_solver`` through the C ABI; its shared
  library ships beside this module (``libdual_newton.so``, or the path in the environment
  variable RMPBENCH_DEMO_LIBRARY);
- ``demo-eq-numba``: a numba kernel in the documented form (rmpbench.compiled.kernels): the
  minimiser of ½xᵀHx + cᵀx on Jx = rdot for a diagonal H, answered SOLVED only when it lies
  within the bounds (else FAILED): the whole answer when no bound is active.

rmpbench finds both through the entry points of ``pyproject.toml`` (group
``rmpbench.solvers``) once the package is installed (``pip install ./examples/plugin``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from rmpbench.c_abi import c_solver
from rmpbench.compiled.kernels import INFO_SIZE, register_kernel
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.status import Status
from rmpbench.words import Family


def dual_newton_c():
    """Entry point: the C-ABI solver of libdual_newton.so (Unavailable when it is missing)."""
    default = Path(__file__).with_name("libdual_newton.so")
    library = os.environ.get("RMPBENCH_DEMO_LIBRARY", str(default))
    return c_solver("dual-newton-c", library, "dual_newton", {"max_iter": 100.0})


class EqState(NamedTuple):
    """The workspace of demo-eq-numba: S = J H⁻¹ Jᵀ (m, m) and its Cholesky factor in place,
    the right-hand side and multipliers (m,), H⁻¹ (n,); info[2]: 1 when the answer left
    the box, 2 for a non-diagonal H."""

    S: np.ndarray
    b: np.ndarray
    hinv: np.ndarray
    info: np.ndarray


_SOLVED = np.int64(Status.SOLVED)
_SINGULAR = np.int64(Status.SINGULAR)
_FAILED = np.int64(Status.FAILED)


@njit(inline="always")
def eq_kernel(state, qp, U):
    """x = H⁻¹(Jᵀy − c) with (J H⁻¹ Jᵀ) y = rdot + J H⁻¹ c; SOLVED only within the bounds."""
    n, m = qp.c.shape[0], qp.rdot.shape[0]
    S, b, hinv, info = state.S, state.b, state.hinv, state.info
    for k in range(info.shape[0]):
        info[k] = np.nan
    if n != hinv.shape[0] or m != b.shape[0]:
        return _FAILED, np.int64(-1)
    for i in range(n):
        for j in range(n):
            if i != j and qp.H[i, j] != 0.0:
                info[2] = 2.0
                return _FAILED, np.int64(0)
        hinv[i] = 1.0 / qp.H[i, i]
    for r in range(m):
        b[r] = qp.rdot[r]
        for i in range(n):
            b[r] += qp.J[r, i] * hinv[i] * qp.c[i]
        for s in range(r + 1):
            v = 0.0
            for i in range(n):
                v += qp.J[r, i] * qp.J[s, i] * hinv[i]
            S[r, s] = v
    for j in range(m):  # S = L Lᵀ in the lower triangle
        p = S[j, j]
        for k in range(j):
            p -= S[j, k] * S[j, k]
        if not p > 1e-14 * (1.0 + abs(S[j, j])):
            return _SINGULAR, np.int64(1)
        S[j, j] = np.sqrt(p)
        for r in range(j + 1, m):
            v = S[r, j]
            for k in range(j):
                v -= S[r, k] * S[j, k]
            S[r, j] = v / S[j, j]
    for r in range(m):  # L u = b, then Lᵀ y = u
        for k in range(r):
            b[r] -= S[r, k] * b[k]
        b[r] /= S[r, r]
    for r in range(m - 1, -1, -1):
        for k in range(r + 1, m):
            b[r] -= S[k, r] * b[k]
        b[r] /= S[r, r]
    for i in range(n):
        x = -qp.c[i]
        for r in range(m):
            x += qp.J[r, i] * b[r]
        x *= hinv[i]
        if x < qp.lb[i] or x > qp.ub[i]:
            info[2] = 1.0
            return _FAILED, np.int64(1)
    for i in range(n):
        x = -qp.c[i]
        for r in range(m):
            x += qp.J[r, i] * b[r]
        U[i] = x * hinv[i]
    for r in range(m):
        U[n + r] = b[r]
    return _SOLVED, np.int64(1)


register_kernel(EqState, eq_kernel)


def _eq_state(n, m, settings, H=None, warm=True) -> EqState:
    return EqState(
        S=np.zeros((m, m)), b=np.zeros(m), hinv=np.zeros(n), info=np.full(INFO_SIZE, np.nan)
    )


def _describe(status, iterations, info) -> str:
    why = {1.0: ": the equality-constrained minimiser leaves the box", 2.0: ": H not diagonal"}
    return f"{status.label}{why.get(float(info[2]), '')}"


def eq_numba():
    """Entry point: the numba kernel demo-eq-numba."""
    return CompiledSolver("demo-eq-numba", Family.NUMBA_PLUGIN, {}, _eq_state, _describe)
