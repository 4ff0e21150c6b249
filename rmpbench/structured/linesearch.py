"""The globalization of dual-newton: an exact line search on the concave dual, and the
Farkas certificate it finds when the dual is unbounded.

Along a direction Δ from y, φ(t) = g(y + tΔ) is concave and piecewise quadratic, and

    φ'(t) = rdotᵀΔ − Σᵢ wᵢ xᵢ(y + tΔ),   w = JᵀΔ,
    xᵢ(y + tΔ) = clip((aᵢ + t wᵢ)/hᵢ, lbᵢ, ubᵢ),   a = Jᵀy − c,

is piecewise linear and non-increasing, with a breakpoint where a variable reaches one of
its bounds, tᵢ = (hᵢ·bound − aᵢ)/wᵢ. :func:`line_search` sorts the positive breakpoints,
finds by bisection the two between which φ' changes sign, and interpolates: the exact
maximiser of φ on [0, ∞). Beyond the last breakpoint every xᵢ with wᵢ ≠ 0 sits on a
bound and φ' is constant,

    φ'(∞) = rdotᵀΔ − max over lb ≤ x ≤ ub of ΔᵀJx;

when it is positive the dual is unbounded along Δ, and Δ is a Farkas certificate that no
x in the box has Jx = rdot (for every such x, Δᵀ(Jx − rdot) < 0). :func:`certify` checks
that margin for a direction and keeps the certificate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Codes of :func:`line_search`.
LS_STEP = 0
LS_UNBOUNDED = 1
LS_NO_ASCENT = 2


@njit(cache=True, forceinline=True, _nrt=False)
def slope(state, qp, b, t, rdelta, rsize):
    """(φ'(t), the size of its terms) for y = Y[b] (its a = Jᵀy − c in A[b]) along
    state.delta (w = Jᵀδ in state.w, rdelta = rdotᵀδ, rsize = Σ|rdot_r δ_r|): a slope
    within rounding × that size is zero to rounding."""
    lb = qp.lb
    ub = qp.ub
    A = state.A
    w = state.w
    hinv = state.hinv
    s = rdelta
    size = rsize
    for i in range(w.shape[0]):
        v = (A[b, i] + t * w[i]) * hinv[i]
        x = lb[i] if v < lb[i] else (ub[i] if v > ub[i] else v)
        s -= w[i] * x
        size += abs(w[i] * x)
    return s, size


@njit(cache=True, forceinline=True, _nrt=False)
def _insert(breaks, k, t):
    """Insert t into the sorted breaks[:k] (insertion sort; allocation-free)."""
    j = k
    while j > 0 and breaks[j - 1] > t:
        breaks[j] = breaks[j - 1]
        j -= 1
    breaks[j] = t


@njit(cache=True, forceinline=True, _nrt=False)
def _breakpoints(state, qp, b):
    """Sort the positive breakpoints tᵢ = (hᵢ·bound − aᵢ)/wᵢ into state.breaks; their count."""
    lb = qp.lb
    ub = qp.ub
    A = state.A
    w = state.w
    h = state.h
    breaks = state.breaks
    k = 0
    for i in range(w.shape[0]):
        wi = w[i]
        if wi != 0.0:
            t = (lb[i] * h[i] - A[b, i]) / wi
            if t > 0.0:
                _insert(breaks, k, t)
                k += 1
            t = (ub[i] * h[i] - A[b, i]) / wi
            if t > 0.0:
                _insert(breaks, k, t)
                k += 1
    return k


@njit(cache=True)
def line_search(state, qp, b):
    """The exact maximiser of φ(t) = g(Y[b] + t·δ) on [0, ∞) (see the module docstring),
    a slope within rounding × the size of its terms counting as zero.

    Returns (code, t): LS_STEP and t* > 0 where φ' reaches zero; LS_UNBOUNDED and the last
    breakpoint (0 if none), φ' staying positive beyond it; LS_NO_ASCENT and 0 when
    φ'(0) is not positive (δ is no ascent direction: F is at the level of rounding).
    """
    J = qp.J
    m, n = J.shape
    delta = state.delta
    w = state.w
    rdelta = 0.0
    rsize = 0.0
    for r in range(m):
        rdelta += qp.rdot[r] * delta[r]
        rsize += abs(qp.rdot[r] * delta[r])
    for i in range(n):
        s = 0.0
        for r in range(m):
            s += J[r, i] * delta[r]
        w[i] = s
    rounding = state.rounding
    d_lo, size = slope(state, qp, b, 0.0, rdelta, rsize)
    if not d_lo > rounding * size:
        return LS_NO_ASCENT, 0.0
    k = _breakpoints(state, qp, b)
    breaks = state.breaks
    lo = -1
    hi = k
    d_hi = 0.0
    while hi - lo > 1:
        mid = (lo + hi) // 2
        d_mid, size = slope(state, qp, b, breaks[mid], rdelta, rsize)
        if d_mid > rounding * size:
            lo = mid
            d_lo = d_mid
        else:
            hi = mid
            d_hi = d_mid
    t_lo = breaks[lo] if lo >= 0 else 0.0
    if hi == k:
        return LS_UNBOUNDED, t_lo
    t_hi = breaks[hi]
    if not d_hi < 0.0:
        return LS_STEP, t_hi  # φ' at zero to rounding from t_hi on
    return LS_STEP, t_lo + d_lo * (t_hi - t_lo) / (d_lo - d_hi)


@njit(cache=True)
def certify(state, qp, b, use_delta):
    """Whether d (state.delta if ``use_delta``, else −F(Y[b])), scaled to ‖d‖∞ = 1, is a
    Farkas certificate: dᵀrdot − max over the box of dᵀJx > rounding × (Σ|d_r rdot_r| +
    Σᵢ|(Jᵀd)ᵢ| max(|lbᵢ|, |ubᵢ|)). Writes d and that relative margin to state.certificate."""
    J = qp.J
    m, n = J.shape
    cert = state.certificate
    norm = 0.0
    for r in range(m):
        d = state.delta[r] if use_delta else -state.F[b, r]
        cert[r] = d
        norm = max(norm, abs(d))
    if not (norm > 0.0 and np.isfinite(norm)):
        return False
    margin = 0.0
    scale = 0.0
    for r in range(m):
        cert[r] /= norm
        margin += cert[r] * qp.rdot[r]
        scale += abs(cert[r] * qp.rdot[r])
    for i in range(n):
        wi = 0.0
        for r in range(m):
            wi += J[r, i] * cert[r]
        margin -= max(wi * qp.lb[i], wi * qp.ub[i])
        scale += abs(wi) * max(abs(qp.lb[i]), abs(qp.ub[i]))
    cert[m] = margin / scale if scale > 0.0 else 0.0
    return margin > state.rounding * scale
