"""A verified reference optimum, and the comparison of any answer with it.

The reference is the solution of the equality-constrained KKT system on an active set of
bounds, found from an exact active-set solver's answer (DAQP, else quadprog) or by primal-dual
active-set iterations, and then *verified*: the KKT conditions

    stationarity      H x + c − Jᵀ ς − ℘⁻ + ℘⁺ = 0          (15)
    primal            J x = rdot,  lb ≤ x ≤ ub              (12)-(13)
    dual              ℘⁻ ≥ 0, ℘⁺ ≥ 0                        (16)
    complementarity   ℘⁻ᵢ (xᵢ − lbᵢ) = 0,  ℘⁺ᵢ (ubᵢ − xᵢ) = 0

must hold to ``tol`` (1e-10 by default) by the scaled KKT residuals of :mod:`rmpbench.kkt`
(the check every answer goes through), with the reference's own ς. A problem whose
reference cannot be verified raises :class:`ReferenceFailure`; no unverified answer is returned."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from rmpbench.errors import InvalidProblem, RmpbenchError
from rmpbench.kkt import kkt_residuals
from rmpbench.problem import QP, Solution, make_qp

_ACTIVE_SET_ROUNDS = 60


class ReferenceFailure(RmpbenchError, RuntimeError):
    """The optimum could not be verified (or the problem has no feasible point)."""

    def __init__(self, message: str, kkt: dict[str, float] | None = None, infeasible=False):
        super().__init__(message)
        self.kkt = kkt or {}
        self.infeasible = infeasible


@dataclass(frozen=True)
class Reference:
    """The verified optimum of one QP.

    Attributes:
        qp: the problem.
        x: optimal x* [rad/s].
        dual: equality multiplier ς* (eq. (15) sign).
        z_lower, z_upper: bound multipliers ℘⁻, ℘⁺ ≥ 0 (eq. (15)).
        active_lower, active_upper: which bounds are active at x*.
        objective: ½x*ᵀHx* + cᵀx*.
        kkt: the scaled KKT residuals of :func:`rmpbench.kkt.kkt_residuals` (primal,
            bounds, dual and kkt, their worst), each ≤ tol.
        source: where the active set came from ("daqp", "quadprog", "active-set").
    """

    qp: QP
    x: np.ndarray
    dual: np.ndarray
    z_lower: np.ndarray
    z_upper: np.ndarray
    active_lower: np.ndarray
    active_upper: np.ndarray
    objective: float
    kkt: dict[str, float]
    source: str

    @property
    def n_active(self) -> int:
        """Number of active bounds."""
        return int(np.count_nonzero(self.active_lower | self.active_upper))

    @property
    def U(self) -> np.ndarray:
        """The PLPE vector U* = [x*; ς*] (Theorem 2)."""
        return np.concatenate([self.x, self.dual])


def _scale(qp: QP) -> float:
    parts = [qp.H, qp.c, qp.J, qp.rdot]
    return max(1.0, *(float(np.max(np.abs(p), initial=0.0)) for p in parts))


def _kkt_on_active_set(qp: QP, lower: np.ndarray, upper: np.ndarray):
    """Solve the KKT system with x fixed at the active bounds; return x, ς, z (= Hx+c−Jᵀς)."""
    n, m = qp.n, qp.m
    fixed = lower | upper
    free = ~fixed
    x = np.zeros(n)
    x[lower] = qp.lb[lower]
    x[upper] = qp.ub[upper]
    nf = int(np.count_nonzero(free))
    K = np.zeros((nf + m, nf + m))
    K[:nf, :nf] = qp.H[np.ix_(free, free)]
    K[:nf, nf:] = -qp.J[:, free].T
    K[nf:, :nf] = qp.J[:, free]
    rhs = np.concatenate(
        [-qp.c[free] - qp.H[np.ix_(free, fixed)] @ x[fixed], qp.rdot - qp.J[:, fixed] @ x[fixed]]
    )
    try:
        sol = np.linalg.solve(K, rhs)
        # one step of iterative refinement
        sol += np.linalg.solve(K, rhs - K @ sol)
    except np.linalg.LinAlgError:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    x[free] = sol[:nf]
    dual = sol[nf:]
    z = qp.H @ x + qp.c - qp.J.T @ dual
    return x, dual, z


def _bound_multipliers(z: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """℘⁻, ℘⁺ of eq. (15) on the active set from z = Hx + c − Jᵀς (0 off it); a variable
    with lb = ub is fixed, so its multiplier may have either sign."""
    both = lower & upper
    z_lo = np.where(both, np.maximum(z, 0.0), np.where(lower, z, 0.0))
    z_hi = np.where(both, np.maximum(-z, 0.0), np.where(upper, -z, 0.0))
    return z_lo, z_hi


def _active_from_point(qp: QP, x: np.ndarray, delta: float):
    lower = x - qp.lb <= delta
    upper = qp.ub - x <= delta
    upper &= ~lower | (qp.lb == qp.ub)
    return lower, upper


def _candidates(qp: QP):
    """Starting points: exact active-set solvers first, then x of the bound-free problem."""
    import qpsolvers

    problem = qpsolvers.Problem(qp.H, qp.c, None, None, qp.J, qp.rdot, qp.lb, qp.ub)
    for name in ("daqp", "quadprog"):
        if name not in qpsolvers.available_solvers:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(problem, solver=name)
        except Exception:
            continue
        if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
            yield name, np.asarray(sol.x, dtype=np.float64)
    none = np.zeros(qp.n, dtype=bool)
    x, _, _ = _kkt_on_active_set(qp, none, none)
    yield "active-set", np.clip(x, qp.lb, qp.ub)


def reference_qp(qp: QP, *, tol: float = 1e-10) -> Reference:
    """The verified optimum of a validated QP: the first active set whose KKT solution has
    every scaled residual of :func:`rmpbench.kkt.kkt_residuals` ≤ ``tol``."""
    # the active-set update's thresholds: a multiplier counts as positive above tol × the
    # data's size, a bound as violated beyond tol × the box's (at most the check's tol·x_ref)
    bound = tol * _scale(qp)
    box = tol * max(float(np.max(np.abs(qp.lb))), float(np.max(np.abs(qp.ub))))
    width = float(np.max(qp.ub - qp.lb, initial=1.0))
    best: dict[str, float] | None = None
    for source, x0 in _candidates(qp):
        lower, upper = _active_from_point(qp, x0, 1e-9 * max(1.0, width))
        seen: set[bytes] = set()
        for _ in range(_ACTIVE_SET_ROUNDS):
            key = np.packbits(np.concatenate([lower, upper])).tobytes()
            if key in seen:
                break
            seen.add(key)
            x, dual, z = _kkt_on_active_set(qp, lower, upper)
            kkt = kkt_residuals(qp, x, dual)
            z_lo, z_hi = _bound_multipliers(z, lower, upper)
            if best is None or kkt["kkt"] < best["kkt"]:
                best = kkt
            if kkt["kkt"] <= tol:
                active = (lower.copy(), upper.copy())
                return Reference(qp, x, dual, z_lo, z_hi, *active, qp.objective(x), kkt, source)
            # primal-dual active-set update: fix violated bounds, free wrong-sign multipliers
            new_lower = (lower & (z_lo > bound)) | (~lower & ~upper & (x < qp.lb - box))
            new_upper = (upper & (z_hi > bound)) | (~lower & ~upper & (x > qp.ub + box))
            new_lower |= lower & (qp.lb == qp.ub)
            new_upper &= ~new_lower
            lower, upper = new_lower, new_upper
    from rmpbench.backends.feasibility import is_feasible

    if is_feasible(qp) is False:
        raise ReferenceFailure(
            "no point satisfies Jx = rdot and the bounds (LP check)", best, infeasible=True
        )
    worst = "" if best is None else ", ".join(f"{k} {v:.2e}" for k, v in best.items())
    raise ReferenceFailure(f"optimum could not be verified to {tol:.1e}: best KKT {worst}", best)


def reference(H, c, J, rdot, lb, ub, *, tol: float = 1e-10) -> Reference:
    """The KKT-verified optimum of min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub.

    Raises:
        ValueError: invalid problem data (naming the argument).
        ReferenceFailure: the problem is infeasible, or no candidate passes the KKT check.
    """
    return reference_qp(make_qp(H, c, J, rdot, lb, ub), tol=tol)


@dataclass(frozen=True)
class Comparison:
    """How far one answer is from the reference.

    Attributes:
        status: the solver's status.
        x_error: ‖x − x*‖∞ [rad/s] of the solver's x, whatever its status (inf when there
            is no x, or it has NaN or infinite entries; so are the next three).
        objective_gap: f(x) − f(x*) (may be negative for an infeasible x).
        equality_residual: ‖Jx − rdot‖∞ [m/s].
        bound_violation: worst violation of lb ≤ x ≤ ub [rad/s].
        passed: status SOLVED and x_error ≤ tol.
        tol: the tolerance used.
    """

    status: str
    x_error: float
    objective_gap: float
    equality_residual: float
    bound_violation: float
    passed: bool
    tol: float


def compare(solution: Solution, ref: Reference, tol: float = 1e-6) -> Comparison:
    """Compare ``solution`` with the verified reference ``ref``; pass at ‖x − x*‖∞ ≤ tol."""
    return compare_to_optimum(solution, ref.qp, ref.x, tol)


def compare_to_optimum(solution: Solution, qp: QP, x_star, tol: float = 1e-6) -> Comparison:
    """Compare ``solution`` with a known optimum x* of ``qp`` (e.g. a stored stream's x_ref)."""
    x_star = np.asarray(x_star, dtype=np.float64)
    x = None if solution.x is None else np.asarray(solution.x, dtype=np.float64)
    if x is not None and x.shape != x_star.shape:
        raise InvalidProblem(f"solution: x has shape {x.shape}, reference has {x_star.shape}")
    if x is None or not np.all(np.isfinite(x)):
        inf = float("inf")
        return Comparison(solution.status, inf, inf, inf, inf, False, tol)
    err = float(np.max(np.abs(x - x_star)))
    return Comparison(
        status=solution.status,
        x_error=err,
        objective_gap=qp.objective(x) - qp.objective(x_star),
        equality_residual=qp.equality_residual(x),
        bound_violation=qp.bound_violation(x),
        passed=solution.solved and err <= tol,
        tol=tol,
    )
