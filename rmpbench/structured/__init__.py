"""Exact methods that use the RMP QP's structure (family "structured (diagonal H)").

dual-newton: generalized Newton on the m multipliers of the equality rows, for a diagonal
H > 0 and bounds as the only inequalities (:mod:`rmpbench.structured.newton`). It solves
the same dual (14)-(16) as the six PLPE methods, with an exact Newton step where they take
a projection–contraction step; it is labelled as its own family, never taken for an
off-the-shelf solver.
"""

from __future__ import annotations

from rmpbench.structured import kernel as _kernel  # noqa: F401  (registers the kernels)
from rmpbench.structured.solver import DESCRIPTION, DualNewtonSolver
from rmpbench.structured.state import (
    DUAL_NEWTON_SPEC,
    NAME,
    DualNewtonState,
    NotApplicable,
    make_state,
)

__all__ = [
    "DESCRIPTION",
    "DUAL_NEWTON_SPEC",
    "NAME",
    "DualNewtonSolver",
    "DualNewtonState",
    "NotApplicable",
    "make_solver",
    "make_state",
]


def make_solver() -> DualNewtonSolver:
    """The registry entry "dual-newton"."""
    return DualNewtonSolver()
