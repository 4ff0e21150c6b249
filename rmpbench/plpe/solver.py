"""The six PLPE methods behind the common solver interface (a compiled kernel each)."""

from __future__ import annotations

import numpy as np

from rmpbench.compiled.kernels import INFO_RESIDUAL
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.plpe.kernel import method_group, plpe_state
from rmpbench.settings import POSITIVE, SettingSpec
from rmpbench.status import Status
from rmpbench.words import Family

#: What each method takes (a preset gives all four; ``trace`` is for the analysis).
PLPE_SPEC: dict[str, SettingSpec] = {
    "tol": SettingSpec(float, 0.0, strict=True, doc="stop at ‖e(U)‖₂ ≤ tol (Algorithm 1)"),
    "max_iter": SettingSpec(int, 1, doc="iteration cap, then status max_iter"),
    "omega": POSITIVE,
    "rcond": POSITIVE,
    "trace": SettingSpec(object),
}

_MESSAGES = {
    Status.SOLVED: "‖e(U)‖₂ ≤ tol",
    Status.MAX_ITER: "max_iter reached before ‖e(U)‖₂ ≤ tol",
    Status.INFEASIBLE: "dual ς reached the ω box: equality and bounds admit no point",
    Status.SINGULAR: "M is singular or badly conditioned (J rank-deficient); the method needs M⁻¹",
    Status.FAILED: "breakdown: non-finite residual or step length",
}


def describe(status: Status, iterations: int, info: np.ndarray) -> str:
    """The message of a PLPE answer: what its status means, ‖e‖₂ and the iterations."""
    return f"{_MESSAGES[status]} (‖e‖₂ = {info[INFO_RESIDUAL]:.3g}, {iterations} iterations)"


def plpe_solver(method: str) -> CompiledSolver:
    """The registry entry of PLPE method ``method`` ("94LVI", "E47", …)."""

    def make_state(n, m, settings, H=None, warm=True):
        return plpe_state(
            method,
            n,
            m,
            settings,
            h_identity=H is None,
            trace=settings.get("trace"),
            warm=warm,
        )

    return CompiledSolver(
        method, Family.PLPE, PLPE_SPEC, make_state, describe, method_group(method)
    )
