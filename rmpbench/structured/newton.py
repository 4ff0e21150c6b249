"""The kernel of dual-newton: exact generalized Newton on the m multipliers of the RMP QP.

For H = diag(h) > 0 the minimiser of the Lagrangian over the box is explicit,
x(y) = clip(H⁻¹(Jᵀy − c), lb, ub), and the dual g(y) is concave with ∇g(y) = −F(y),
F(y) = J x(y) − rdot. Newton's method solves F(y) = 0, and the kernel answers SOLVED only
when F vanishes to rounding. iterations = the Newton directions computed (0 when the warm
start is already optimal). The derivation: docs/method.md, "The structured method".
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import MAX_ITER_CODE as _MAX_ITER
from rmpbench.status import SOLVED_CODE as _SOLVED
from rmpbench.structured.evaluation import (
    dual_value,
    evaluate,
    rounding_floor,
    same_piece,
    step_residual,
)
from rmpbench.structured.linesearch import LS_NO_ASCENT, LS_UNBOUNDED, certify, line_search
from rmpbench.structured.spd import factor, pivoted_solve, solve, solve3


@njit(cache=True, forceinline=True, _nrt=False)
def newton_matrix(state, qp, b, weight):
    """state.M (full) ← J W Jᵀ, W = H⁻¹ on the free variables of X[b] (lbᵢ < xᵢ < ubᵢ),
    ``weight`` × H⁻¹ on the others with lbᵢ < ubᵢ, 0 on fixed ones: J D H⁻¹ Jᵀ for weight
    0."""
    J = qp.J
    lb = qp.lb
    ub = qp.ub
    m, n = J.shape
    M = state.M
    d = state.size  # scratch: W
    for i in range(n):
        x = state.X[b, i]
        if lb[i] < x < ub[i]:
            d[i] = state.hinv[i]
        else:  # a fixed variable (lb = ub) never moves: no weight
            d[i] = weight * state.hinv[i] if lb[i] < ub[i] else 0.0
    for p in range(m):
        for q in range(p + 1):
            s = 0.0
            for i in range(n):
                s += J[p, i] * d[i] * J[q, i]
            M[p, q] = s
            M[q, p] = s


@njit(cache=True, forceinline=True, _nrt=False)
def _direction3(state, qp, b):
    """For m = 3: J D H⁻¹ Jᵀ summed in scalars and Δ = −M⁻¹F by its adjugate; False when
    the matrix is singular to rcond (then the generic path regularizes it)."""
    J = qp.J
    lb = qp.lb
    ub = qp.ub
    X = state.X
    m00 = 0.0
    m10 = 0.0
    m11 = 0.0
    m20 = 0.0
    m21 = 0.0
    m22 = 0.0
    for i in range(X.shape[1]):
        x = X[b, i]
        if lb[i] < x < ub[i]:
            d = state.hinv[i]
            j0 = J[0, i]
            j1 = J[1, i]
            j2 = J[2, i]
            d0 = d * j0
            d1 = d * j1
            d2 = d * j2
            m00 += d0 * j0
            m10 += d1 * j0
            m11 += d1 * j1
            m20 += d2 * j0
            m21 += d2 * j1
            m22 += d2 * j2
    delta = state.delta
    delta[0] = state.F[b, 0]
    delta[1] = state.F[b, 1]
    delta[2] = state.F[b, 2]
    return solve3(m00, m10, m11, m20, m21, m22, state.rcond, delta)


@njit(cache=True)
def _direction_rows(state, qp, b, res):
    """:func:`newton_direction` where m ≠ 3 or the 3×3 solve found J D H⁻¹ Jᵀ singular
    (compiled on its own: the hot path of m = 3 stays small)."""
    m = qp.J.shape[0]
    delta = state.delta
    if m != 3:
        newton_matrix(state, qp, b, 0.0)
        if factor(state.M, m, state.rcond):
            for r in range(m):
                delta[r] = -state.F[b, r]
            solve(state.M, m, delta)
            return 0
    for r in range(m):
        delta[r] = state.F[b, r]
    newton_matrix(state, qp, b, max(state.regularization, res))
    pivoted_solve(state.M, m, state.perm, state.rcond, delta, state.zm)
    return 1


@njit(cache=True, forceinline=True, _nrt=False)
def newton_direction(state, qp, b, res):
    """state.delta ← Δ for y = Y[b], the Newton step (J D H⁻¹ Jᵀ) Δ = −F(y); returns 0.

    Where J D H⁻¹ Jᵀ has a pivot ratio ≤ rcond, Δ is the basic solution of
    (J D H⁻¹ Jᵀ + δ J (I − D) H⁻¹ Jᵀ) Δ = −F instead, δ = max(regularization, res), res the
    relative ‖F(y)‖; returns 1. The variables at a bound count with weight δ, so Δ also
    moves y where no free variable answers, by a step that shrinks with F (as
    Levenberg–Marquardt's). The pivoted solve drops the directions under rcond: no step is
    taken along a null space of the matrix (J rank-deficient: rounding only).
    """
    if qp.J.shape[0] == 3 and _direction3(state, qp, b):
        return 0
    return _direction_rows(state, qp, b, res)


@njit(cache=True, forceinline=True, _nrt=False)
def step_to(state, b, t, tau):
    """Y[t] ← Y[b] + tau·Δ."""
    for r in range(state.Y.shape[1]):
        state.Y[t, r] = state.Y[b, r] + tau * state.delta[r]


@njit(cache=True)
def sufficient_ascent(state, qp, b, t):
    """The full step from Y[b] to Y[t] raised g by ≥ armijo × its slope −F(Y[b])ᵀΔ."""
    slope = 0.0
    for r in range(state.Y.shape[1]):
        slope -= state.F[b, r] * state.delta[r]
    gain = dual_value(state, qp, t) - dual_value(state, qp, b)
    return slope > 0.0 and gain >= state.armijo * slope


@njit(cache=True)
def _probe(state, qp, b):
    """state.delta ← −(J W Jᵀ + εI)⁻¹F(Y[b]), W as the regularized direction's and
    ε = √(rcond·regularization) × the largest diagonal of J H⁻¹ Jᵀ: a direction that
    also reaches what the pivoted solve drops (the null space of Jᵀ, where an rdot out
    of J's range shows); False when even that has no factor."""
    J = qp.J
    m, n = J.shape
    scale = 0.0
    for p in range(m):
        s = 0.0
        for i in range(n):
            s += J[p, i] * J[p, i] * state.hinv[i]
        scale = max(scale, s)
    eps = np.sqrt(state.rcond * state.regularization) * (scale if scale > 0.0 else 1.0)
    newton_matrix(state, qp, b, state.regularization)
    for r in range(m):
        state.M[r, r] += eps
        state.delta[r] = -state.F[b, r]
    if not factor(state.M, m, 0.0):
        return False
    solve(state.M, m, state.delta)
    return True


@njit(cache=True)
def _no_ascent(state, qp, b, res):
    """Where Δ is no ascent direction: (SOLVED, 0) when F has vanished to rounding, else
    the probe's line search: (INFEASIBLE, 0) with a certificate, (−1, its step) to go on
    from, (INACCURATE, 0) when it finds nothing either."""
    if res <= state.rounding:
        return _SOLVED, 0.0
    if certify(state, qp, b, False):
        return _INFEASIBLE, 0.0
    if not _probe(state, qp, b):
        return _INACCURATE, 0.0
    outcome, tau = line_search(state, qp, b)
    if outcome == LS_UNBOUNDED and certify(state, qp, b, True):
        return _INFEASIBLE, 0.0
    if outcome == LS_NO_ASCENT or not tau > 0.0:
        return _INACCURATE, 0.0
    return -1, tau


@njit(cache=True)
def _searched(state, qp, b, res, reach):
    """The exact line search from Y[b] along Δ: (−1, the step length, at most ``reach``:
    finite for a regularized direction), or (the status to stop with, 0): INFEASIBLE with
    a certificate (Δ, or −F), or what :func:`_no_ascent` finds where Δ is no ascent."""
    outcome, tau = line_search(state, qp, b)
    if outcome == LS_NO_ASCENT:
        return _no_ascent(state, qp, b, res)
    if outcome == LS_UNBOUNDED:
        if certify(state, qp, b, True):
            return _INFEASIBLE, 0.0
        if not tau > 0.0:
            return (-1, reach) if np.isfinite(reach) else _no_ascent(state, qp, b, res)
        tau = np.inf  # φ' stays positive: as far as the reach allows
    return -1, min(tau, reach)


@njit(cache=True)
def _exhausted(state, qp, b):
    """The status after max_steps: INFEASIBLE when −F(Y[b]) or the probe's direction
    (:func:`_probe`) is a certificate, else MAX_ITER."""
    if certify(state, qp, b, False):
        return _INFEASIBLE
    if _probe(state, qp, b):
        outcome, _ = line_search(state, qp, b)
        if outcome == LS_UNBOUNDED and certify(state, qp, b, True):
            return _INFEASIBLE
    return _MAX_ITER


@njit(cache=True)
def _exact_step(state, qp, b, t, res_t):
    """The step from Y[b] to Y[t] stayed on its piece, so F vanished to the solve's
    rounding: measured by F's own sizes, or by the step's where they are smaller (a zero
    optimum, :func:`step_residual`)."""
    if not same_piece(state, qp, b, t):
        return False
    return res_t <= state.rounding or step_residual(state, qp, b, t) <= state.rounding


@njit(cache=True, forceinline=True, _nrt=False)
def iterate(state, qp):
    """Newton from y = Y[0] (the derivation: docs/method.md, "The structured method").

    Each pass takes a step from Y[b] to Y[t]: the full Newton step, kept when it is exact
    (F vanished and the free set repeated, or F at the floor of its own rounding) or
    raises g enough; else (and after a regularized direction) the exact line search's, a
    regularized one no longer than a reach that grows ×4 while it binds (so that y
    travels no further than it must along a ridge of the dual, where x(y) would lose
    digits, and still as far as an unbounded dual needs).

    Returns (status, steps, b, searches, regularized, residual): b the buffer of the last
    iterate, searches the line searches, regularized the regularized steps, residual the
    relative ‖F‖ at the last iterate.
    """
    floor = rounding_floor(qp.c.shape[0], qp.rdot.shape[0])
    # int64, not the literals 0 and 1: a literal b would compile each callee twice
    b, t = np.int64(0), np.int64(1)
    res = evaluate(state, qp, b)
    steps = searches = regularized = 0
    status = _SOLVED
    search = False
    capped = False
    reach = 1.0  # the longest regularized step, ×4 each time it binds, back to 1 if not
    done = res <= floor
    while not done:
        if not search:
            if steps >= state.max_steps:
                status = _exhausted(state, qp, b)
                break
            code = newton_direction(state, qp, b, res)
            if code < 0:
                status = _FAILED
                break
            steps += 1
            capped = code != 0
            if capped:
                regularized += 1
                search = True
        tau = 1.0
        if search:
            searches += 1
            status, tau = _searched(state, qp, b, res, reach if capped else np.inf)
            if status >= 0:
                break
            status = _SOLVED
            if capped:
                reach = 4.0 * reach if tau == reach else 1.0
        step_to(state, b, t, tau)
        res_t = evaluate(state, qp, t)
        done = res_t <= floor or _exact_step(state, qp, b, t, res_t)
        if done or search or sufficient_ascent(state, qp, b, t):
            b = t
            t = 1 - b
            res = res_t
            search = False
        else:
            search = True  # the full step is not kept: search along the same Δ
    return status, steps, b, searches, regularized, res
