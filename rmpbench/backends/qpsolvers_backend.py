"""Every installed qpsolvers backend as a registry entry (qpsolvers' own names)."""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import qpsolvers

from rmpbench.backends._common import answer, paper_dual, primal_start, raised
from rmpbench.backends.settings_specs import qpsolvers_spec
from rmpbench.problem import QP, Solution


def _iterations(extras: dict) -> int | None:
    for key in ("iterations", "iter"):
        if key in extras:
            value = extras[key]
            if np.ndim(value) == 0:
                return int(value)
            return int(np.asarray(value).ravel()[0])
    info = extras.get("info")
    for attr in ("iter", "iterations"):
        if info is not None and hasattr(info, attr):
            return int(getattr(info, attr))
    return None


class QpsolversBackend:
    """A qpsolvers backend called through ``qpsolvers.solve_problem``."""

    family = "qpsolvers"

    def __init__(self, name: str) -> None:
        self.name = name

    @property
    def spec(self):
        """The settings this backend takes (None: unknown, not checked)."""
        return qpsolvers_spec(self.name)

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """Solve ``qp``; ``warm_start`` (a Solution or an (n,) x) becomes qpsolvers' initvals."""
        initvals = primal_start(qp, warm_start)
        problem = qpsolvers.Problem(qp.H, qp.c, None, None, qp.J, qp.rdot, qp.lb, qp.ub)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(
                    problem, solver=self.name, initvals=initvals, **settings
                )
        except Exception as exc:
            return raised(self.name, exc, start)
        elapsed = time.perf_counter() - start
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        return answer(
            self.name,
            qp,
            sol.x,
            found=bool(sol.found),
            message="backend reports success" if sol.found else "backend found no solution",
            start=start,
            wall=elapsed,
            dual=paper_dual(sol.y, qp.m),
            iterations=_iterations(extras),
            build_time=getattr(sol, "build_time", None),
            solve_time=getattr(sol, "solve_time", None),
        )


def installed_backends() -> list[str]:
    """Names of the qpsolvers backends that import on this machine."""
    return sorted(qpsolvers.available_solvers)
