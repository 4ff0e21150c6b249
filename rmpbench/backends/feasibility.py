"""An independent feasibility check of {x : Jx = rdot, lb ≤ x ≤ ub} (an LP)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from rmpbench.problem import QP


def is_feasible(qp: QP) -> bool | None:
    """True if a point satisfies Jx = rdot and the bounds, False if none does, None if unknown.

    Solved as the LP min 0 s.t. Jx = rdot, lb ≤ x ≤ ub with HiGHS (scipy.optimize.linprog).
    """
    res = linprog(
        np.zeros(qp.n),
        A_eq=qp.J,
        b_eq=qp.rdot,
        bounds=np.column_stack([qp.lb, qp.ub]),
        method="highs",
    )
    if res.status == 0:
        return True
    if res.status == 2:
        return False
    return None
