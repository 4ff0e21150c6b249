"""What "solved" and "infeasible" must mean: the checks every answer goes through.

An answer a solver labels solved keeps that label only if it is feasible to the preset's
``feasibility_tol``; otherwise it becomes FAILED, with the violation in its message. A
problem a solver calls infeasible keeps that label only if an LP finds no feasible point.
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.feasibility import is_feasible
from rmpbench.presets import Preset
from rmpbench.problem import QP
from rmpbench.status import Status


def checked_status(qp: QP, x: np.ndarray | None, status: Status, preset: Preset):
    """(status, note): ``status`` unchanged unless it fails a check; note is "" or why it
    was relabelled."""
    if status == Status.INFEASIBLE and is_feasible(qp) is True:
        return Status.FAILED, "reported infeasible, but an LP finds a feasible point"
    if status != Status.SOLVED or x is None:
        return status, ""
    violation = max(qp.equality_residual(x), qp.bound_violation(x))
    if violation > preset.feasibility_tol:
        return Status.FAILED, (
            f"reported solved, but the point violates the constraints by {violation:.3g}"
            f" > feasibility_tol {preset.feasibility_tol:g}"
        )
    return status, ""
