"""dual-newton behind the common solver interface: a compiled kernel that also refuses a
dense H before solving and hands its Farkas certificate back with an infeasible answer."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rmpbench.compiled.kernels import INFO_RESIDUAL
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.problem import QP, Solution
from rmpbench.status import Status
from rmpbench.structured.state import (
    DUAL_NEWTON_SPEC,
    INFO_LINE_SEARCHES,
    INFO_REGULARIZED,
    NAME,
    NotApplicable,
    diagonal_of,
    make_state,
)
from rmpbench.words import Family

#: The family's description, for listings and the report.
DESCRIPTION = "structured (diagonal H)"

_MESSAGES = {
    Status.SOLVED: "F(y) vanished to rounding; bounds and complementarity checked",
    Status.MAX_ITER: "max_steps Newton steps without F(y) vanishing",
    Status.INFEASIBLE: "the dual is unbounded: a Farkas certificate d in extras['certificate']",
    Status.INACCURATE: "no ascent direction left while F(y) is above rounding",
    Status.FAILED: "breakdown: non-finite data or a check of the answer failed",
    Status.NOT_APPLICABLE: "H is not diagonal",
}


def describe(status: Status, iterations: int, info: np.ndarray) -> str:
    """The message of an answer: what its status means, the relative ‖F‖, the steps."""
    return (
        f"{_MESSAGES.get(status, status.label)} (‖F‖ relative {info[INFO_RESIDUAL]:.3g}, "
        f"{iterations} Newton steps, {int(info[INFO_LINE_SEARCHES])} line searches)"
    )


class DualNewtonSolver(CompiledSolver):
    """The registry entry "dual-newton" (family "structured"): see
    :mod:`rmpbench.structured.newton` for the method."""

    description = DESCRIPTION

    def __init__(self) -> None:
        super().__init__(NAME, Family.STRUCTURED, DUAL_NEWTON_SPEC, make_state, describe)

    def solve(self, qp: QP, settings: dict[str, Any], warm_start: Any = None) -> Solution:
        """As :meth:`CompiledSolver.solve`; a dense H is refused (status NOT_APPLICABLE,
        "n/a") before solving. extras: line_searches, regularized_steps, and with
        INFEASIBLE the certificate d (m,) (dᵀrdot > max over the box of dᵀJx) and its
        margin relative to its scale."""
        start = time.perf_counter()
        try:
            diagonal_of(qp.H, qp.n)
        except NotApplicable as exc:
            return Solution(
                solver=self.name,
                status=Status.NOT_APPLICABLE,
                message=f"n/a: {exc}",
                wall_time=time.perf_counter() - start,
            )
        sol = super().solve(qp, settings, warm_start)
        state = self._state_for(qp, settings, warm=warm_start is not None)
        sol.extras["line_searches"] = int(state.info[INFO_LINE_SEARCHES])
        sol.extras["regularized_steps"] = int(state.info[INFO_REGULARIZED])
        if sol.status == Status.INFEASIBLE:
            sol.extras["certificate"] = state.certificate[: qp.m].copy()
            sol.extras["certificate_margin"] = float(state.certificate[qp.m])
        return sol
