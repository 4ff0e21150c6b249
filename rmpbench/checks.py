"""What "solved" and "infeasible" must mean: the checks every answer goes through.

An answer a solver labels solved keeps that label only if

- it is feasible to the preset's ``feasibility_tol`` (absolute, as the paper's units are);
  otherwise it becomes FAILED;
- it is optimal by scaled KKT residuals to the preset's ``kkt_tol``; otherwise it becomes
  INACCURATE, and the residuals are kept with it.

A problem a solver calls infeasible keeps that label only if an LP finds no feasible point.

The scaled residuals are those of :mod:`rmpbench.kkt` (relative to the data, so that
scaling H, c, J and rdot leaves them as they are); an answer without a dual ς gets the ς
that best fits stationarity on its free variables.
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.feasibility import is_feasible
from rmpbench.kkt import kkt_residuals
from rmpbench.presets import Preset
from rmpbench.problem import QP
from rmpbench.status import Status


def checked_status(
    qp: QP, x: np.ndarray | None, status: Status, preset: Preset, dual: np.ndarray | None = None
):
    """(status, note, residuals): ``status`` unchanged unless it fails a check; note is ""
    or why it was relabelled; residuals are the scaled KKT residuals of an answer labelled
    solved (else an empty dict)."""
    if status == Status.INFEASIBLE and is_feasible(qp) is True:
        return Status.FAILED, "reported infeasible, but an LP finds a feasible point", {}
    if status != Status.SOLVED or x is None:
        return status, "", {}
    if np.shape(x) != (qp.n,) or not np.all(np.isfinite(x)):
        return Status.FAILED, "reported solved, but the point has NaN or infinite entries", {}
    violation = max(qp.equality_residual(x), qp.bound_violation(x))
    if violation > preset.feasibility_tol:
        return (
            Status.FAILED,
            f"reported solved, but the point violates the constraints by {violation:.3g}"
            f" > feasibility_tol {preset.feasibility_tol:g}",
            {},
        )
    residuals = kkt_residuals(qp, x, dual)
    if residuals["kkt"] > preset.kkt_tol:
        worst = max(("primal", "bounds", "dual"), key=residuals.get)
        return (
            Status.INACCURATE,
            f"reported solved, but its scaled KKT residual is {residuals['kkt']:.2g} ({worst})"
            f" > kkt_tol {preset.kkt_tol:g}",
            residuals,
        )
    return status, "", residuals


__all__ = ["checked_status", "kkt_residuals"]
