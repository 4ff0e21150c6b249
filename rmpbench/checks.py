"""What "solved" must mean: the checks every answer labelled solved goes through.

An answer a solver labels solved keeps that label only if it is feasible to the preset's
``feasibility_tol``; otherwise it becomes FAILED, with the violation in its message.
"""

from __future__ import annotations

import numpy as np

from rmpbench.presets import Preset
from rmpbench.problem import QP
from rmpbench.status import Status


def checked_status(qp: QP, x: np.ndarray | None, status: Status, preset: Preset):
    """(status, note): ``status`` unchanged unless it is SOLVED and x fails a check; note is
    "" or why it was relabelled."""
    if status != Status.SOLVED or x is None:
        return status, ""
    violation = max(qp.equality_residual(x), qp.bound_violation(x))
    if violation > preset.feasibility_tol:
        return Status.FAILED, (
            f"reported solved, but the point violates the constraints by {violation:.3g}"
            f" > feasibility_tol {preset.feasibility_tol:g}"
        )
    return status, ""
