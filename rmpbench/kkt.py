"""The scaled KKT check of one answer: the one implementation (numba), and its numpy face.

For min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub (eqs. (12)-(13)), an answer x with its
equality multiplier ς (the paper's sign, eq. (15)) has the residuals

    primal   ‖Jx − rdot‖∞ / max(‖Jx‖∞, ‖rdot‖∞, ‖J‖·x_ref)
    bounds   worst violation of lb ≤ x ≤ ub / x_ref
    dual     maxᵢ min(|gᵢ| / g_ref, dᵢ / x_ref),  g = Hx + c − Jᵀς (eq. (15)),
             g_ref = max(‖Hx‖∞, ‖c‖∞, ‖Jᵀς‖∞, ‖H‖·x_ref), x_ref = max(‖lb‖∞, ‖ub‖∞, ‖x‖∞),
             dᵢ the distance from xᵢ to the bound the sign of gᵢ needs (gᵢ > 0: the lower)
    kkt      the worst of the three

with ‖·‖ of a matrix its largest entry. They are relative to the data: scaling H, c, J and
rdot by any factor (which leaves x* where it is) leaves them as they are. The terms
‖J‖·x_ref and ‖H‖·x_ref are the size the products could have in the box, so that data at
rest (rdot and c near 0 at the ends of a path) do not turn rounding into a residual of 1.

"dual" is zero exactly when stationarity, dual feasibility and complementarity hold (for
each i, either the bound multiplier gᵢ = ℘⁻ᵢ − ℘⁺ᵢ vanishes or xᵢ sits on the bound its sign
calls for); it needs no threshold for which bounds are active. An answer without ς gets
the ς that best fits stationarity on its free variables (least squares): the check from
the primal alone.

:func:`answer_residuals` is the kernel (called from compiled code by
:mod:`rmpbench.verify`); :func:`kkt_residuals` is its face for a :class:`~rmpbench.problem.QP`
(used by :mod:`rmpbench.checks` and :mod:`rmpbench.reference`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.problem import QP

#: Entries of the kernel's output: the scaled residuals, then the absolute constraint
#: violation max(‖Jx − rdot‖∞, bound violation).
RESIDUALS = ("primal", "bounds", "dual", "kkt", "violation")
#: Free variables: farther than this times x_ref from both bounds.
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
    ``out`` (5,), in the order of :data:`RESIDUALS`: the scaled residuals primal, bounds,
    dual and kkt (their worst) of the module docstring, then the absolute violation of the
    constraints.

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


def kkt_residuals(qp: QP, x: np.ndarray, dual: np.ndarray | None = None) -> dict[str, float]:
    """The scaled KKT residuals primal, bounds, dual and kkt (the worst) of x (n,) with the
    equality multiplier ``dual`` (m,) of eq. (15), fitted when None, of another shape or not
    finite (see the module docstring); all inf when x is not a finite (n,) vector."""
    x = np.asarray(x, dtype=np.float64)
    out = np.full(len(RESIDUALS), np.inf)
    if x.shape == (qp.n,) and np.all(np.isfinite(x)):
        use_dual = dual is not None and np.shape(dual) == (qp.m,)
        given = np.asarray(dual, dtype=np.float64) if use_dual else np.full(qp.m, np.nan)
        arrays = (qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub, x, given)
        data = [np.ascontiguousarray(a, dtype=np.float64) for a in arrays]
        answer_residuals(*data, use_dual, residual_work(qp.n, qp.m), out)
    return {k: float(v) for k, v in zip(RESIDUALS[:4], out, strict=False)}


__all__ = ["RESIDUALS", "answer_residuals", "kkt_residuals", "residual_work"]
