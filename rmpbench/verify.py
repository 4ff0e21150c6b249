"""Every step of a closed loop checked after the loop: a step labelled solved keeps that label
only if its answer passes the checks of cross-validation (:mod:`rmpbench.checks`).

The loop (compiled or python-api) acts on the solver's own verdict; this post-pass, outside
the timed loop, rebuilds each step's QP from θ_k with the same compiled scheme
(:func:`rmpbench.scheme.build_step`, eqs. (9)-(13)) and checks the answer θ̇_k:

- feasible to the preset's ``feasibility_tol``: ‖J θ̇ − ṙ‖∞ and the bound violation, absolute
  (else the step becomes FAILED);
- optimal to the preset's ``kkt_tol`` by the scaled KKT residuals of :mod:`rmpbench.kkt`
  (else INACCURATE). Where the loop kept no dual (the compiled loop records θ̇ only), the
  multiplier ς is the least-squares fit of stationarity on the free variables, and the
  bound multipliers are judged by their sign: the check from the primal alone.

The residuals of each step come from :func:`rmpbench.kkt.answer_residuals`, the kernel
behind cross-validation's check too. Steps the solver did not label solved are left as
they are.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.compiled.bundles import step_buffers
from rmpbench.kkt import RESIDUALS, answer_residuals, residual_work
from rmpbench.scheme import build_step
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import SOLVED_CODE as _SOLVED
from rmpbench.status import Status


@njit(cache=True, inline="always")
def _verdict(status, residuals, feasibility_tol, kkt_tol):
    """The status of a step labelled ``status`` with ``residuals`` (as checked_status)."""
    if status != _SOLVED:
        return status
    if residuals[4] > feasibility_tol:
        return _FAILED
    if residuals[3] > kkt_tol:
        return _INACCURATE
    return status


@njit(cache=True)
def _verify_steps(robot, scheme, steps, status, tolerances, residuals, scratch):
    """The body of :func:`verify_steps`: ``steps`` is (θ, r_d, ṙ_d, θ̇, ς, use_dual),
    ``tolerances`` (feasibility_tol, kkt_tol), ``scratch`` the step's buffers."""
    theta, r_d, rdot_d, theta_dot, dual, use_dual = steps
    feasibility_tol, kkt_tol = tolerances
    qp, pos, fk, jac, work = scratch
    N = status.shape[0]
    for k in range(N):
        for j in range(5):
            residuals[k, j] = np.nan
        if status[k] != _SOLVED:
            continue
        build_step(robot, scheme, theta[k], r_d[k], rdot_d[k], qp, pos, fk, jac)
        answer_residuals(
            qp.H,
            qp.c,
            qp.J,
            qp.rdot,
            qp.lb,
            qp.ub,
            theta_dot[k],
            dual[k],
            use_dual,
            work,
            residuals[k],
        )
        status[k] = _verdict(status[k], residuals[k], feasibility_tol, kkt_tol)


def verify_steps(
    robot,
    scheme,
    theta: np.ndarray,
    r_d: np.ndarray,
    rdot_d: np.ndarray,
    theta_dot: np.ndarray,
    status: np.ndarray,
    feasibility_tol: float,
    kkt_tol: float,
    dual: np.ndarray | None = None,
) -> np.ndarray:
    """Check every step a closed loop labelled solved; relabel in ``status`` (N,) those that
    fail: FAILED when infeasible beyond ``feasibility_tol``, INACCURATE when a scaled KKT
    residual exceeds ``kkt_tol``.

    Args:
        robot, scheme: the loop's RobotBundle and SchemeBundle.
        theta: θ_k [rad] (N+1, n); theta_dot: the answers θ̇_k [rad/s] (N, n).
        r_d, rdot_d: r_d(t_k) [m], ṙ_d(t_k) [m/s] (N+1, m).
        dual: the solvers' ς_k (N, m_eq), NaN where a step has none (m_eq: m, or 0 in the
            cost form); None: fit every ς (the compiled loop).

    Returns:
        The residuals (N, 5), columns :data:`RESIDUALS`, NaN on steps not labelled solved.
    """
    N, n = theta_dot.shape
    m = r_d.shape[1]
    m_eq = 0 if scheme.cost else m  # the QP's equality rows (none in the cost form)
    use_dual = dual is not None
    duals = np.ascontiguousarray(dual, dtype=np.float64) if use_dual else np.full((N, m_eq), np.nan)
    residuals = np.empty((N, len(RESIDUALS)))
    qp, jac = step_buffers(n, m, m_eq)
    steps = (theta, r_d, rdot_d, theta_dot, duals, use_dual)
    scratch = (qp, np.zeros(m), np.zeros((n + 4, 6)), jac, residual_work(n, m_eq))
    tolerances = (float(feasibility_tol), float(kkt_tol))
    _verify_steps(robot, scheme, steps, status, tolerances, residuals, scratch)
    return residuals


def relabel_note(status: int, residuals: np.ndarray, feasibility_tol: float, kkt_tol: float) -> str:
    """Why a step labelled solved was relabelled ``status`` (the wording of rmpbench.checks)."""
    if status == Status.FAILED:
        return (
            f"reported solved, but the point violates the constraints by {residuals[4]:.3g}"
            f" > feasibility_tol {feasibility_tol:g}"
        )
    worst = RESIDUALS[int(np.argmax(residuals[:3]))]
    return (
        f"reported solved, but its scaled KKT residual is {residuals[3]:.2g} ({worst})"
        f" > kkt_tol {kkt_tol:g}"
    )


__all__ = ["RESIDUALS", "relabel_note", "verify_steps"]
