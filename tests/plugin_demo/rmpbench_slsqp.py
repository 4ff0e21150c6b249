"""A solver plug-in for rmpbench, as another package would ship it: SciPy's SLSQP.

Registered through the entry point group ``rmpbench.solvers`` (see the test that installs
it: tests/test_plugins.py).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from rmpbench import Solution, Status


class SlsqpSolver:
    """min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub with scipy.optimize.minimize(SLSQP)."""

    name = "scipy-slsqp"
    family = "plugin"

    def solve(self, qp, settings, warm_start=None):
        x0 = (
            np.zeros(qp.n)
            if warm_start is None
            else np.asarray(getattr(warm_start, "x", warm_start))
        )
        start = time.perf_counter()
        res = minimize(
            lambda x: 0.5 * x @ qp.H @ x + qp.c @ x,
            x0[: qp.n],
            jac=lambda x: qp.H @ x + qp.c,
            constraints=[
                {"type": "eq", "fun": lambda x: qp.J @ x - qp.rdot, "jac": lambda x: qp.J}
            ],
            bounds=list(zip(qp.lb, qp.ub, strict=True)),
            method="SLSQP",
            options={"ftol": float(settings.get("ftol", 1e-14)), "maxiter": 500},
        )
        return Solution(
            solver=self.name,
            status=Status.SOLVED if res.success else Status.FAILED,
            x=res.x if res.success else None,
            message=str(res.message),
            iterations=int(res.nit),
            wall_time=time.perf_counter() - start,
        )


def make_solver():
    """The entry point: a zero-argument callable returning the solver."""
    return SlsqpSolver()


def broken():
    """An entry point that fails, to show that a broken plug-in stops nothing."""
    raise RuntimeError("this plug-in is broken on purpose")
