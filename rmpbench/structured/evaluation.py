"""x(y), F(y) and the dual value of dual-newton at one iterate (see
:mod:`rmpbench.structured.newton` for the method).

The state holds two evaluation buffers b = 0, 1 (current and trial): Y[b] = y,
A[b] = Jᵀy − c, X[b] = x(y) = clip(H⁻¹A[b], lb, ub) and F[b] = J x(y) − rdot. The loops
run along J's rows (it is stored by rows); for m = 3, the RMP QP's task size, the three
rows are carried in scalars (the generic loops keep their sums in memory, which cost a
third more per evaluation).
"""

from __future__ import annotations

from numba import njit

#: The unit roundoff u = 2⁻⁵³ of float64.
UNIT_ROUNDOFF = 1.1102230246251565e-16


@njit(cache=True, forceinline=True, _nrt=False)
def rounding_floor(n, m):
    """(n + m + 2)·u: a bound on the relative rounding error of F_r's evaluation (each xⱼ
    from a sum of m + 1 terms, then a sum of n + 1 terms)."""
    return (n + m + 2) * UNIT_ROUNDOFF


@njit(cache=True, forceinline=True, _nrt=False)
def _relative(f, size):
    e = abs(f)
    return e / size if size > 0.0 else e


@njit(cache=True, forceinline=True, _nrt=False)
def _evaluate3(state, qp, b):
    """:func:`evaluate` for m = 3, the rows in scalars."""
    J = qp.J
    c = qp.c
    lb = qp.lb
    ub = qp.ub
    hinv = state.hinv
    A = state.A
    X = state.X
    y0 = state.Y[b, 0]
    y1 = state.Y[b, 1]
    y2 = state.Y[b, 2]
    f0 = -qp.rdot[0]
    f1 = -qp.rdot[1]
    f2 = -qp.rdot[2]
    s0 = abs(f0)
    s1 = abs(f1)
    s2 = abs(f2)
    for i in range(c.shape[0]):
        j0 = J[0, i]
        j1 = J[1, i]
        j2 = J[2, i]
        p0 = j0 * y0
        p1 = j1 * y1
        p2 = j2 * y2
        a = p0 + p1 + p2 - c[i]
        A[b, i] = a
        v = a * hinv[i]
        if v < lb[i]:
            x = lb[i]
            t = abs(x)
        elif v > ub[i]:
            x = ub[i]
            t = abs(x)
        else:
            x = v
            t = (abs(c[i]) + abs(p0) + abs(p1) + abs(p2)) * hinv[i]
        X[b, i] = x
        f0 += j0 * x
        f1 += j1 * x
        f2 += j2 * x
        s0 += abs(j0) * t
        s1 += abs(j1) * t
        s2 += abs(j2) * t
    state.F[b, 0] = f0
    state.F[b, 1] = f1
    state.F[b, 2] = f2
    worst = _relative(f0, s0)
    e = _relative(f1, s1)
    if not e <= worst:
        worst = e
    e = _relative(f2, s2)
    if not e <= worst:
        worst = e
    return worst


@njit(cache=True)
def _evaluate_rows(state, qp, b):
    """:func:`evaluate` for any m (row-wise passes, T = state.size the sizes of the xⱼ)."""
    J = qp.J
    c = qp.c
    lb = qp.lb
    ub = qp.ub
    rdot = qp.rdot
    m, n = J.shape
    A = state.A
    X = state.X
    T = state.size
    hinv = state.hinv
    for i in range(n):
        A[b, i] = -c[i]
        T[i] = abs(c[i])
    for r in range(m):
        yr = state.Y[b, r]
        for i in range(n):
            p = J[r, i] * yr
            A[b, i] += p
            T[i] += abs(p)
    for i in range(n):
        v = A[b, i] * hinv[i]
        if v < lb[i]:
            X[b, i] = lb[i]
            T[i] = abs(lb[i])
        elif v > ub[i]:
            X[b, i] = ub[i]
            T[i] = abs(ub[i])
        else:
            X[b, i] = v
            T[i] *= hinv[i]
    worst = 0.0
    for r in range(m):
        f = -rdot[r]
        size = abs(rdot[r])
        for i in range(n):
            f += J[r, i] * X[b, i]
            size += abs(J[r, i]) * T[i]
        state.F[b, r] = f
        e = _relative(f, size)
        if not e <= worst:
            worst = e
    return worst


@njit(cache=True, forceinline=True, _nrt=False)
def evaluate(state, qp, b):
    """From y = Y[b]: A[b] = Jᵀy − c, X[b] = x(y), F[b] = F(y).

    Returns the relative residual maxᵣ |F_r| / S_r, S_r = |rdot_r| + Σⱼ |J_rj| Tⱼ the size
    of what F_r is computed from: Tⱼ = |xⱼ| at a bound and (|cⱼ| + Σᵣ|J_rj y_r|)/hⱼ for a
    free xⱼ = (Σᵣ J_rj y_r − cⱼ)/hⱼ (the terms whose difference it is; the capped
    regularized steps keep y from the far ends of an unbounded set of dual optima, where
    this would excuse a lot); NaN with a NaN anywhere.
    """
    if qp.J.shape[0] == 3:
        return _evaluate3(state, qp, b)
    return _evaluate_rows(state, qp, b)


@njit(cache=True)
def step_residual(state, qp, b, t):
    """The relative residual of F[t] against the sizes of the step that made Y[t] from
    Y[b]: as :func:`evaluate`'s, with |y_t,s| + |y_b,s| for |y_t,s| in the free xⱼ's sizes.

    y_t = y_b + τΔ carries a rounding error of about u·(|y_b| + |τΔ|), and F(y_t) that
    error times J D H⁻¹ Jᵀ, however small F's own terms are. Where the optimum is y* = 0
    (rdot = 0 and c = 0: the corner of a path), a warm start's step lands on y of the size
    of that error, F is no difference of larger terms, and its relative residual by
    :func:`evaluate` stays near 1 at every step, though x(y) is exact to u·|x_b|."""
    J = qp.J
    c = qp.c
    lb = qp.lb
    ub = qp.ub
    rdot = qp.rdot
    m, n = J.shape
    X = state.X
    T = state.size
    for i in range(n):
        x = X[t, i]
        if x == lb[i] or x == ub[i]:
            T[i] = abs(x)
        else:
            s = abs(c[i])
            for r in range(m):
                s += abs(J[r, i]) * (abs(state.Y[t, r]) + abs(state.Y[b, r]))
            T[i] = s * state.hinv[i]
    worst = 0.0
    for r in range(m):
        size = abs(rdot[r])
        for i in range(n):
            size += abs(J[r, i]) * T[i]
        e = _relative(state.F[t, r], size)
        if not e <= worst:
            worst = e
    return worst


@njit(cache=True, forceinline=True, _nrt=False)
def same_piece(state, qp, b, t):
    """Every variable has the same status (lower, free or upper) at X[b] and at X[t]."""
    lb = qp.lb
    ub = qp.ub
    X = state.X
    for i in range(X.shape[1]):
        xb = X[b, i]
        xt = X[t, i]
        if (xb == lb[i]) != (xt == lb[i]) or (xb == ub[i]) != (xt == ub[i]):
            return False
    return True


@njit(cache=True)
def dual_value(state, qp, b):
    """g(Y[b]) = ½xᵀHx + cᵀx − yᵀ(Jx − rdot) at x = X[b] = Σᵢ xᵢ(½hᵢxᵢ − aᵢ) + yᵀrdot."""
    g = 0.0
    for i in range(state.X.shape[1]):
        x = state.X[b, i]
        g += x * (0.5 * state.h[i] * x - state.A[b, i])
    for r in range(state.Y.shape[1]):
        g += state.Y[b, r] * qp.rdot[r]
    return g
