"""cvxpy as a modelling cross-check: the same QP stated as a cvxpy problem."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rmpbench.backends._common import answer, raised
from rmpbench.backends.settings_specs import library_spec
from rmpbench.problem import QP, Solution
from rmpbench.settings import SettingSpec
from rmpbench.status import Status
from rmpbench.words import Clock

#: cvxpy solvers registered as "cvxpy-<name>" when installed.
CVXPY_SOLVERS = ("CLARABEL", "OSQP")


class CvxpyBackend:
    """min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub built with cvxpy and solved by ``solver``."""

    family = "cvxpy"

    def __init__(self, solver: str) -> None:
        self.solver = solver
        self.name = f"cvxpy-{solver.lower()}"

    @property
    def spec(self):
        """cvxpy's verbose and the solver's own settings (cvxpy passes them through)."""
        spec = library_spec(self.solver.lower())
        return None if spec is None else {"verbose": SettingSpec(bool), **spec}

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """Build and solve the cvxpy problem (``warm_start`` is not used by cvxpy here)."""
        import cvxpy as cp

        start = time.perf_counter()
        try:
            x = cp.Variable(qp.n)
            equality = qp.J @ x == qp.rdot
            objective = 0.5 * cp.quad_form(x, cp.psd_wrap(qp.H)) + qp.c @ x
            problem = cp.Problem(cp.Minimize(objective), [equality, x >= qp.lb, x <= qp.ub])
            problem.solve(solver=self.solver, **settings)
        except Exception as exc:
            return raised(self.name, exc, start)
        elapsed = time.perf_counter() - start
        stats = problem.solver_stats
        dual = equality.dual_value
        sol = answer(
            self.name,
            qp,
            x.value,
            found=problem.status in ("optimal", "optimal_inaccurate"),
            message=f"cvxpy status {problem.status!r}",
            start=start,
            wall=elapsed,
            dual=None if dual is None else -np.asarray(dual, dtype=np.float64),
            iterations=None if stats.num_iters is None else int(stats.num_iters),
            build_time=stats.setup_time,
            solve_time=stats.solve_time,  # the solver's own time, as cvxpy reads it
            clock=Clock.SOLVER,
        )
        if problem.status == "optimal_inaccurate" and sol.solved:
            sol.status = Status.INACCURATE  # cvxpy's own verdict
        return sol


def installed_cvxpy_solvers() -> list[str]:
    """The entries of :data:`CVXPY_SOLVERS` that cvxpy can use here."""
    try:
        import cvxpy as cp
    except ImportError:
        return []
    have = set(cp.installed_solvers())
    return [s for s in CVXPY_SOLVERS if s in have]
