"""The six PLPE methods behind the common solver interface."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rmpbench.plpe.blocks import workspace
from rmpbench.plpe.core import ST_SINGULAR
from rmpbench.plpe.entries import ENTRIES
from rmpbench.plpe.methods import METHOD_CODES
from rmpbench.problem import QP, STATUSES, Solution

_MESSAGES = {
    "solved": "‖e(U)‖₂ ≤ tol",
    "max_iter": "max_iter reached before ‖e(U)‖₂ ≤ tol",
    "infeasible": "dual ς reached the ω box: equality and bounds admit no point",
    "singular": "M is singular or badly conditioned (J rank-deficient); the method needs M⁻¹",
    "failed": "breakdown: non-finite residual or step length",
}


def initial_vector(qp: QP, warm_start: Any) -> np.ndarray:
    """U⁰ = [x; ς] from a warm start: a Solution (its U, else x), an (n+m,) U or an (n,) x.

    Without a warm start U⁰ = 0 (cold start).
    """
    n, m = qp.n, qp.m
    U = np.zeros(n + m)
    if warm_start is None:
        return U
    if isinstance(warm_start, Solution):
        if warm_start.U is not None and warm_start.U.shape == (n + m,):
            return np.array(warm_start.U, dtype=np.float64)
        if warm_start.x is not None:
            U[:n] = warm_start.x
            if warm_start.dual is not None and warm_start.dual.shape == (m,):
                U[n:] = warm_start.dual
        return U
    arr = np.asarray(warm_start, dtype=np.float64)
    if arr.shape == (n + m,):
        return arr.copy()
    if arr.shape == (n,):
        U[:n] = arr
        return U
    raise ValueError(f"warm_start: expected shape ({n + m},) or ({n},), got {arr.shape}")


class PLPESolver:
    """One of the paper's six methods (eqs. (22)-(27)) run by the compiled core."""

    family = "plpe"

    def __init__(self, method: str) -> None:
        self.name = method
        self.code = METHOD_CODES[method]

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """Solve ``qp`` with settings tol, max_iter, omega, rcond (from the preset)."""
        unknown = set(settings) - {"tol", "max_iter", "omega", "rcond", "trace"}
        if unknown:
            raise ValueError(f"settings: unknown PLPE settings {sorted(unknown)}")
        U = initial_vector(qp, warm_start)
        F, V = workspace(qp.n, qp.m)
        trace = settings.get("trace")
        trace = np.zeros(0) if trace is None else trace
        h_identity = bool(np.array_equal(qp.H, np.eye(qp.n)))
        start = time.perf_counter()
        code, iters, res = ENTRIES[self.code](
            qp.H,
            qp.J,
            qp.c,
            qp.rdot,
            qp.lb,
            qp.ub,
            U,
            float(settings["tol"]),
            int(settings["max_iter"]),
            float(settings["omega"]),
            float(settings["rcond"]),
            F,
            V,
            trace,
            h_identity,
        )
        elapsed = time.perf_counter() - start
        status = STATUSES[code]
        usable = code != ST_SINGULAR and np.all(np.isfinite(U))
        return Solution(
            solver=self.name,
            status=status,
            x=U[: qp.n].copy() if usable else None,
            dual=U[qp.n :].copy() if usable else None,
            message=_MESSAGES[status] + f" (‖e‖₂ = {res:.3g}, {iters} iterations)",
            iterations=int(iters),
            wall_time=elapsed,
            solve_time=elapsed,
            U=U if usable else None,
            residual=float(res),
        )
