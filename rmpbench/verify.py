"""Every step of a closed loop checked after the loop: a step labelled solved keeps that label
only if its answer passes the checks of cross-validation (:mod:`rmpbench.checks`).

The loop (compiled or python-api) acts on the solver's own verdict; this post-pass, outside
the timed loop, rebuilds each step's QP from θ_k with the same compiled scheme
(:func:`rmpbench.scheme.build_step`, eqs. (9)-(13)) and checks the answer θ̇_k:

- feasible to the preset's ``feasibility_tol``: ‖J θ̇ − ṙ‖∞ and the bound violation, absolute
  (else the step becomes FAILED);
- optimal to the preset's ``kkt_tol`` by the scaled KKT residuals of
  :func:`rmpbench.checks.kkt_residuals` (else INACCURATE). Where the loop kept no dual (the
  compiled loop records θ̇ only), the multiplier ς is the least-squares fit of
  stationarity on the free variables, Hx + c = Jᵀς there (Householder QR with column
  pivoting), and the bound multipliers are judged by their sign: that is the check from
  the primal alone.

One kernel, :func:`answer_residuals`, computes the residuals of one answer; it is tested
against :mod:`rmpbench.checks` on right and wrong answers. Steps the solver did not label
solved are left as they are.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.compiled.bundles import step_buffers
from rmpbench.scheme import build_step
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import SOLVED_CODE as _SOLVED
from rmpbench.status import Status

#: Columns of the residuals array: the scaled KKT residuals of rmpbench.checks, then the
#: absolute constraint violation max(‖Jx − rdot‖∞, bound violation).
RESIDUALS = ("primal", "bounds", "dual", "kkt", "violation")
#: Free variables: farther than this times x_ref from both bounds (as rmpbench.checks).
_FREE_MARGIN = 1e-9
#: Columns of J[:, free]ᵀ shorter than this times the longest count as rank-deficient (the
#: cut-off of numpy's lstsq, rcond=None).
_EPS = float(np.finfo(np.float64).eps)


@njit(cache=True, inline="always")
def _ratio(num, den):
    if den > 0.0:
        return num / den
    return 0.0 if num == 0.0 else np.inf


@njit(cache=True)
def _reflect(A, rhs, v, k, rows, m, alpha):
    """Apply the Householder reflection that maps column k of A (rows k.. of ``rows``) onto
    ``alpha`` eₖ to the columns after k and to ``rhs``; v (n,) is scratch."""
    for r in range(k, rows):
        v[r] = A[r, k]
    v[k] -= alpha
    vv = 0.0
    for r in range(k, rows):
        vv += v[r] * v[r]
    if vv == 0.0:
        return
    for j in range(k + 1, m):
        s = 0.0
        for r in range(k, rows):
            s += v[r] * A[r, j]
        s *= 2.0 / vv
        for r in range(k, rows):
            A[r, j] -= s * v[r]
    s = 0.0
    for r in range(k, rows):
        s += v[r] * rhs[r]
    s *= 2.0 / vv
    for r in range(k, rows):
        rhs[r] -= s * v[r]


@njit(cache=True)
def _pivot(A, perm, k, rows, m):
    """Swap into column k of A the remaining column of the largest norm; that norm."""
    best, p = -1.0, k
    for j in range(k, m):
        s = 0.0
        for r in range(k, rows):
            s += A[r, j] * A[r, j]
        if s > best:
            best, p = s, j
    if p != k:
        for r in range(rows):
            A[r, k], A[r, p] = A[r, p], A[r, k]
        perm[k], perm[p] = perm[p], perm[k]
    return np.sqrt(best)


@njit(cache=True)
def _fit_dual(J, g, free, A, rhs, v, z, perm, y):
    """y (m,) minimising ‖J[:, free]ᵀ y − g[free]‖₂: Householder QR with column pivoting of
    the (nf × m) matrix J[:, free]ᵀ in the scratch A (n, m); rhs, v (n,), z (m,), perm (m,)
    int64 are scratch too. Directions of numerical rank deficiency get y = 0 (a basic
    least-squares solution)."""
    m, n = J.shape
    rows = 0
    for i in range(n):
        if free[i]:
            for j in range(m):
                A[rows, j] = J[j, i]
            rhs[rows] = g[i]
            rows += 1
    for j in range(m):
        perm[j] = j
        z[j] = 0.0
    rank = 0
    first = 0.0
    for k in range(min(rows, m)):
        norm = _pivot(A, perm, k, rows, m)
        if k == 0:
            first = norm
        if norm == 0.0 or norm <= _EPS * max(rows, m) * first:
            break
        alpha = -norm if A[k, k] >= 0.0 else norm
        _reflect(A, rhs, v, k, rows, m, alpha)
        A[k, k] = alpha
        rank += 1
    for k in range(rank - 1, -1, -1):
        s = rhs[k]
        for j in range(k + 1, rank):
            s -= A[k, j] * z[j]
        z[k] = s / A[k, k]
    for j in range(m):
        y[perm[j]] = z[j]


@njit(cache=True)
def _finite(a):
    for v in a:
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True)
def _free_set(x, lb, ub, x_ref, m, free):
    """Mark in ``free`` the variables off both bounds (all, when fewer than m are)."""
    count = 0
    for i in range(x.shape[0]):
        free[i] = (x[i] - lb[i] > _FREE_MARGIN * x_ref) and (ub[i] - x[i] > _FREE_MARGIN * x_ref)
        if free[i]:
            count += 1
    if count < m:
        for i in range(x.shape[0]):
            free[i] = True


@njit(cache=True)
def _gradient(H, c, x, g):
    """g = Hx + c; (‖Hx‖∞, ‖H‖max, ‖c‖∞)."""
    n = x.shape[0]
    hx_max, h_max, c_max = 0.0, 0.0, 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += H[i, j] * x[j]
            h_max = max(h_max, abs(H[i, j]))
        g[i] = s + c[i]
        hx_max = max(hx_max, abs(s))
        c_max = max(c_max, abs(c[i]))
    return hx_max, h_max, c_max


@njit(cache=True)
def _primal(J, rdot, x, lb, ub, x_ref):
    """(‖Jx − rdot‖∞, its scaled residual, the worst bound violation)."""
    m, n = J.shape
    eq, jx_max, rd_max, j_max = 0.0, 0.0, 0.0, 0.0
    for r in range(m):
        s = 0.0
        for i in range(n):
            s += J[r, i] * x[i]
            j_max = max(j_max, abs(J[r, i]))
        eq = max(eq, abs(s - rdot[r]))
        jx_max = max(jx_max, abs(s))
        rd_max = max(rd_max, abs(rdot[r]))
    box = 0.0
    for i in range(n):
        box = max(box, lb[i] - x[i], x[i] - ub[i])
    return eq, _ratio(eq, max(jx_max, rd_max, j_max * x_ref)), box


@njit(cache=True)
def _dual(J, y, g, x, lb, ub, x_ref, g_parts):
    """The scaled dual residual (stationarity, sign and complementarity) of ς = y, with
    g = Hx + c on entry (overwritten by Hx + c − Jᵀς); g_parts: (‖Hx‖∞, ‖H‖max, ‖c‖∞)."""
    m, n = J.shape
    hx_max, h_max, c_max = g_parts
    jts_max = 0.0
    for i in range(n):
        s = 0.0
        for r in range(m):
            s += J[r, i] * y[r]
        g[i] -= s
        jts_max = max(jts_max, abs(s))
    g_ref = max(hx_max, c_max, jts_max, h_max * x_ref)
    worst = 0.0
    for i in range(n):
        distance = x[i] - lb[i] if g[i] > 0.0 else ub[i] - x[i]
        per = min(_ratio(abs(g[i]), g_ref), max(distance, 0.0) / max(x_ref, 1e-300))
        worst = max(worst, per)
    return worst


@njit(cache=True)
def answer_residuals(H, c, J, rdot, lb, ub, x, dual, use_dual, work, out):
    """The checks of one answer x (n,) of min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub into
    ``out`` (5,): the scaled residuals primal, bounds, dual and kkt (their worst) of
    :func:`rmpbench.checks.kkt_residuals`, then the absolute violation of the constraints.

    ``dual`` (m,): the equality multiplier ς (paper's sign, eq. (15)) to check with when
    ``use_dual`` and finite; else ς is fitted on the free variables (the check from the
    primal alone). ``work``: a :func:`residual_work` of the problem's size.
    """
    m = J.shape[0]
    A, rhs, v, z, perm, y, g, free = work
    if not _finite(x):
        for j in range(5):
            out[j] = np.inf
        return
    x_ref = 0.0
    for i in range(x.shape[0]):
        x_ref = max(x_ref, abs(lb[i]), abs(ub[i]), abs(x[i]))
    _free_set(x, lb, ub, x_ref, m, free)
    g_parts = _gradient(H, c, x, g)
    if use_dual and _finite(dual):
        for r in range(m):
            y[r] = dual[r]
    else:
        _fit_dual(J, g, free, A, rhs, v, z, perm, y)
    eq, primal, box = _primal(J, rdot, x, lb, ub, x_ref)
    out[0] = primal
    out[1] = _ratio(box, x_ref)
    out[2] = _dual(J, y, g, x, lb, ub, x_ref, g_parts)
    out[3] = max(out[0], out[1], out[2])
    out[4] = max(eq, box)


def residual_work(n: int, m: int) -> tuple:
    """Scratch of :func:`answer_residuals` for n variables and m equalities."""
    return (
        np.zeros((n, m)),
        np.zeros(n),
        np.zeros(n),
        np.zeros(m),
        np.zeros(m, dtype=np.int64),
        np.zeros(m),
        np.zeros(n),
        np.zeros(n, dtype=np.bool_),
    )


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
def _verify_steps(robot, scheme, theta, r_d, rdot_d, theta_dot, dual, use_dual, status,
                  feasibility_tol, kkt_tol, residuals, qp, pos, fk, jac, work):  # fmt: skip
    N = status.shape[0]
    for k in range(N):
        for j in range(5):
            residuals[k, j] = np.nan
        if status[k] != _SOLVED:
            continue
        build_step(robot, scheme, theta[k], r_d[k], rdot_d[k], qp, pos, fk, jac)
        answer_residuals(
            qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub, theta_dot[k], dual[k], use_dual,
            work, residuals[k],
        )  # fmt: skip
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
    _verify_steps(
        robot, scheme, theta, r_d, rdot_d, theta_dot, duals, use_dual, status,
        float(feasibility_tol), float(kkt_tol), residuals, qp, np.zeros(m),
        np.zeros((n + 4, 6)), jac, residual_work(n, m_eq),
    )  # fmt: skip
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


__all__ = ["RESIDUALS", "answer_residuals", "relabel_note", "residual_work", "verify_steps"]
