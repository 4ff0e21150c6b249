"""What "solved" and "infeasible" must mean: the checks every answer goes through.

An answer a solver labels solved keeps that label only if

- it is feasible to the preset's ``feasibility_tol`` (absolute, as the paper's units are);
  otherwise it becomes FAILED;
- it is optimal by scaled KKT residuals to the preset's ``kkt_tol``; otherwise it becomes
  INACCURATE, and the residuals are kept with it.

A problem a solver calls infeasible keeps that label only if an LP finds no feasible point.

The scaled residuals (:func:`kkt_residuals`) are relative to the data, so that scaling the
problem's H, c, J and rdot by any factor (which leaves x* where it is) leaves them as they
are, from 1e-8 to 1e8:

    primal   ‖Jx − rdot‖∞ / max(‖Jx‖∞, ‖rdot‖∞, ‖J‖·x_ref)
    bounds   worst violation of lb ≤ x ≤ ub / x_ref
    dual     maxᵢ min(|gᵢ| / g_ref, dᵢ / x_ref),  g = Hx + c − Jᵀς (eq. (15)),
             g_ref = max(‖Hx‖∞, ‖c‖∞, ‖Jᵀς‖∞, ‖H‖·x_ref), x_ref = max(‖lb‖∞, ‖ub‖∞, ‖x‖∞),
             dᵢ the distance from xᵢ to the bound the sign of gᵢ needs (gᵢ > 0: the lower)

with ‖·‖ of a matrix its largest entry: the terms ‖J‖·x_ref and ‖H‖·x_ref are the size
the products could have in the box, so that data at rest (rdot and c near 0 at the ends
of a path) do not turn rounding into a relative residual of 1.

"dual" is zero exactly when stationarity, dual feasibility and complementarity hold (for
each i, either the multiplier gᵢ vanishes or xᵢ sits on the bound its sign calls for), and
it needs no threshold for which bounds are active. An answer without a dual ς gets the ς
that best fits stationarity on its free variables (least squares).
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.feasibility import is_feasible
from rmpbench.presets import Preset
from rmpbench.problem import QP
from rmpbench.status import Status


def _ratio(num: float, den: float) -> float:
    if den > 0.0:
        return num / den
    return 0.0 if num == 0.0 else float("inf")


def _fitted_dual(qp: QP, x: np.ndarray, x_ref: float) -> np.ndarray:
    free = (x - qp.lb > 1e-9 * x_ref) & (qp.ub - x > 1e-9 * x_ref)
    if np.count_nonzero(free) < qp.m:
        free[:] = True
    g = qp.H @ x + qp.c
    return np.linalg.lstsq(qp.J[:, free].T, g[free], rcond=None)[0]


def kkt_residuals(qp: QP, x: np.ndarray, dual: np.ndarray | None) -> dict[str, float]:
    """The scaled KKT residuals of (x, ς) (see the module docstring); "kkt" is the worst."""
    x = np.asarray(x, dtype=np.float64)
    inf = np.inf
    if x.shape != (qp.n,) or not np.all(np.isfinite(x)):
        return {"primal": inf, "bounds": inf, "dual": inf, "kkt": inf}
    x_ref = max(np.max(np.abs(qp.lb)), np.max(np.abs(qp.ub)), np.max(np.abs(x)))
    if dual is None or np.shape(dual) != (qp.m,) or not np.all(np.isfinite(dual)):
        dual = _fitted_dual(qp, x, x_ref)
    Jx = qp.J @ x
    primal = _ratio(
        float(np.max(np.abs(Jx - qp.rdot), initial=0.0)),
        max(
            float(np.max(np.abs(Jx), initial=0.0)),
            float(np.max(np.abs(qp.rdot), initial=0.0)),
            float(np.max(np.abs(qp.J), initial=0.0)) * x_ref,
        ),
    )
    bounds = _ratio(qp.bound_violation(x), x_ref)
    Hx, Jts = qp.H @ x, qp.J.T @ dual
    g = Hx + qp.c - Jts
    g_ref = max(
        np.max(np.abs(Hx)), np.max(np.abs(qp.c)), np.max(np.abs(Jts)), np.max(np.abs(qp.H)) * x_ref
    )
    distance = np.where(g > 0.0, x - qp.lb, qp.ub - x)
    per = np.minimum(
        np.array([_ratio(abs(v), g_ref) for v in g]), np.maximum(distance, 0.0) / max(x_ref, 1e-300)
    )
    dual_res = float(np.max(per, initial=0.0))
    return {
        "primal": primal,
        "bounds": bounds,
        "dual": dual_res,
        "kkt": max(primal, bounds, dual_res),
    }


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
