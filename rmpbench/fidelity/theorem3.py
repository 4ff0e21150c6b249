"""Theorem 3 (eq. (28)) along M5 (eq. (26)) in exact rational arithmetic: the form of eqs.
(18)-(19) with G = I + (Mᵀ)⁻¹, the exact optimum U* of integer data, and M5's iterates with
both sides of (28) and the terms of the expansion (30) (see :mod:`rmpbench.fidelity`)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from rmpbench.fidelity.exact import (
    Vector,
    dot,
    frac_matrix,
    frac_vector,
    inverse,
    matvec,
    quad,
    rank,
    solve,
    transpose,
)
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp

#: ω of eq. (18), exactly as rmpbench's float form uses it (1e10).
OMEGA = 10**10


def exact_form(data: dict) -> dict:
    """M, q, U⁻, U⁺ of eqs. (18)-(19) as fractions, and G = I + (Mᵀ)⁻¹ of Theorem 3."""
    H, J = frac_matrix(data["H"]), frac_matrix(data["J"])
    n, m = len(H), len(J)
    N = n + m
    M = [[Fraction(0)] * N for _ in range(N)]
    for i in range(n):
        for j in range(n):
            M[i][j] = H[i][j]
        for r in range(m):
            M[i][n + r] = -J[r][i]
            M[n + r][i] = J[r][i]
    q = frac_vector(data["c"]) + [-v for v in frac_vector(data["rdot"])]
    lower = frac_vector(data["lb"]) + [Fraction(-OMEGA)] * m
    upper = frac_vector(data["ub"]) + [Fraction(OMEGA)] * m
    MTinv = inverse(transpose(M))
    if MTinv is None:
        raise ValueError("M is singular (J rank-deficient): G = I + (Mᵀ)⁻¹ does not exist")
    G = [[MTinv[i][j] + (1 if i == j else 0) for j in range(N)] for i in range(N)]
    return {"M": M, "q": q, "lower": lower, "upper": upper, "G": G, "n": n, "m": m}


def exact_error(form: dict, U: Vector) -> Vector:
    """e(U) = U − P_Ω(U − (MU + q)) (eq. (29)), exactly."""
    MU = matvec(form["M"], U)
    return [
        u - min(max(u - (a + b), lo), hi)
        for u, a, b, lo, hi in zip(U, MU, form["q"], form["lower"], form["upper"], strict=True)
    ]


def exact_m5_rule(form: dict, e: Vector) -> tuple[Vector, Fraction]:
    """(Q e, ρ) of M5 (eq. (26)): Q = Mᵀ, ρ = ‖e‖² / ‖e‖²_{M(I+Mᵀ)} = ‖e‖² / (eᵀMe + ‖Mᵀe‖²)."""
    M = form["M"]
    w = matvec(transpose(M), e)
    ee = dot(e, e)
    return w, ee / (quad(e, M, e) + dot(w, w))


def exact_optimum(data: dict) -> dict:
    """The exact optimum U* = [x*; ς*] of integer (or rational) data, with its bound
    multipliers, from the active set of :func:`rmpbench.reference.reference_qp`, solved and
    verified (the four KKT conditions, eqs. (12)-(16)) in exact arithmetic.

    Returns a dict with x, dual, z_lower, z_upper, U (fractions), ``kkt_exact`` (True when
    every condition holds exactly) and ``unique`` (the rows of J and the unit rows of every
    bound x* lies on, active or not, linearly independent: with H positive definite, x*,
    ς* and ℘± are then unique).
    """
    ref = reference_qp(float_qp(data))
    p = _fractions(data)
    lower = [bool(v) for v in ref.active_lower]
    upper = [bool(v) and not lower[i] for i, v in enumerate(ref.active_upper)]
    x, dual = _active_set_solution(p, lower, upper)
    z_lower, z_upper, kkt = _kkt(p, x, dual, lower, upper)
    return {
        "x": x,
        "dual": dual,
        "z_lower": z_lower,
        "z_upper": z_upper,
        "U": x + dual,
        "kkt": kkt,
        "kkt_exact": all(kkt.values()),
        "unique": _independent(p, x),
    }


def _fractions(data: dict) -> dict:
    """H and J (matrices), c, rdot, lb and ub (vectors) of ``data`` as fractions."""
    out = {key: frac_matrix(data[key]) for key in ("H", "J")}
    return out | {key: frac_vector(data[key]) for key in ("c", "rdot", "lb", "ub")}


def _active_set_solution(p: dict, lower: list[bool], upper: list[bool]):
    """(x, ς): x at the active bounds, the rest and ς from the KKT system on the active set,
    [[H_ff, −J_fᵀ], [J_f, 0]] [x_f; ς] = [−c_f − H_fF x_F; rdot − J_F x_F]."""
    H, J, c, rdot = p["H"], p["J"], p["c"], p["rdot"]
    n, m = len(H), len(J)
    fixed = [i for i in range(n) if lower[i] or upper[i]]
    free = [i for i in range(n) if i not in fixed]
    x = [Fraction(0)] * n
    for i in fixed:
        x[i] = p["lb"][i] if lower[i] else p["ub"][i]
    nf = len(free)
    K = [[Fraction(0)] * (nf + m) for _ in range(nf + m)]
    rhs = [Fraction(0)] * (nf + m)
    for a, i in enumerate(free):
        for b, j in enumerate(free):
            K[a][b] = H[i][j]
        for r in range(m):
            K[a][nf + r] = -J[r][i]
            K[nf + r][a] = J[r][i]
        rhs[a] = -c[i] - sum((H[i][j] * x[j] for j in fixed), Fraction(0))
    for r in range(m):
        rhs[nf + r] = rdot[r] - sum((J[r][j] * x[j] for j in fixed), Fraction(0))
    sol = solve(K, [[v] for v in rhs])
    if sol is None:
        raise ValueError("the KKT system on the reference's active set is singular")
    for a, i in enumerate(free):
        x[i] = sol[a][0]
    return x, [sol[nf + r][0] for r in range(m)]


def _kkt(p: dict, x: Vector, dual: Vector, lower: list[bool], upper: list[bool]):
    """(℘⁻, ℘⁺, checks): the bound multipliers from Hx + c − Jᵀς = ℘⁻ − ℘⁺ (eq. (15)) on
    the active bounds, and whether each KKT condition holds exactly."""
    H, J, c, rdot, lb, ub = (p[key] for key in ("H", "J", "c", "rdot", "lb", "ub"))
    n, m = len(H), len(J)
    z = [
        sum((H[i][j] * x[j] for j in range(n)), Fraction(0))
        + c[i]
        - sum((J[r][i] * dual[r] for r in range(m)), Fraction(0))
        for i in range(n)
    ]
    z_lower = [z[i] if lower[i] else Fraction(0) for i in range(n)]
    z_upper = [-z[i] if upper[i] else Fraction(0) for i in range(n)]
    kkt = {
        "stationarity": all(z[i] - z_lower[i] + z_upper[i] == 0 for i in range(n)),
        "primal": all(
            sum((J[r][i] * x[i] for i in range(n)), Fraction(0)) == rdot[r] for r in range(m)
        )
        and all(lb[i] <= x[i] <= ub[i] for i in range(n)),
        "dual": all(v >= 0 for v in z_lower + z_upper),
        "complementarity": all(
            z_lower[i] * (x[i] - lb[i]) == 0 and z_upper[i] * (ub[i] - x[i]) == 0 for i in range(n)
        ),
    }
    return z_lower, z_upper, kkt


def _independent(p: dict, x: Vector) -> bool:
    """The rows of J and the unit rows of every bound x touches (strongly or weakly active)
    linearly independent."""
    J, lb, ub = p["J"], p["lb"], p["ub"]
    n = len(x)
    touching = [i for i in range(n) if x[i] == lb[i] or x[i] == ub[i]]
    rows = [list(row) for row in J] + [[Fraction(int(j == i)) for j in range(n)] for i in touching]
    return rank(rows) == len(rows)


def float_qp(data: dict):
    """The QP of ``data`` in floats (for the reference solver)."""
    return make_qp(
        np.array(data["H"], dtype=float),
        np.array(data["c"], dtype=float),
        np.array(data["J"], dtype=float),
        np.array(data["rdot"], dtype=float),
        np.array(data["lb"], dtype=float),
        np.array(data["ub"], dtype=float),
    )


def exact_m5_trace(data: dict, Ustar: Vector, iterations: int, *, stop_at_failure=True) -> list:
    """M5 from U⁰ = 0 in exact arithmetic, with both sides of (28) and the terms of (30) at
    each iteration k (the step U_k → U_{k+1}); stops after the first failure of (28) (with
    ``stop_at_failure``), at e(U_k) = 0, or after ``iterations`` steps.

    Each row: k, U_k, U_{k+1}, ee = ‖e(U_k)‖², ρ, before = ‖U_k − U*‖²_G,
    after = ‖U_{k+1} − U*‖²_G, decrease = ρ‖e‖², bound = before − decrease, holds
    (after ≤ bound), and the cross terms vGw = vᵀGw, wGv = wᵀGv (v = U_k − U*, w = Qe) with
    paper30 = before − 2ρvᵀGw + ρ²wᵀGw (the right-hand side of (30) as the paper writes it;
    after = before − ρ(vᵀGw + wᵀGv) + ρ²wᵀGw is the true expansion).
    """
    form = exact_form(data)
    G = form["G"]
    N = len(Ustar)
    U = [Fraction(0)] * N
    rows = []
    for k in range(iterations):
        e = exact_error(form, U)
        ee = dot(e, e)
        if ee == 0:
            break
        w, rho = exact_m5_rule(form, e)
        U_next = [u - rho * d for u, d in zip(U, w, strict=True)]
        v0 = [a - b for a, b in zip(U, Ustar, strict=True)]
        v1 = [a - b for a, b in zip(U_next, Ustar, strict=True)]
        before, after = quad(v0, G, v0), quad(v1, G, v1)
        vGw, wGv, wGw = quad(v0, G, w), quad(w, G, v0), quad(w, G, w)
        assert after == before - rho * (vGw + wGv) + rho * rho * wGw  # the true expansion
        rows.append(
            {
                "k": k,
                "U": U,
                "U_next": U_next,
                "e": e,
                "ee": ee,
                "rho": rho,
                "before": before,
                "after": after,
                "decrease": rho * ee,
                "bound": before - rho * ee,
                "holds": after <= before - rho * ee,
                "vGw": vGw,
                "wGv": wGv,
                "rho_wGw": rho * wGw,
                "paper30": before - 2 * rho * vGw + rho * rho * wGw,
            }
        )
        if stop_at_failure and not rows[-1]["holds"]:
            break
        U = U_next
    return rows
