"""Fidelity to the paper: where its statements and its formulas can be read more than one way.

Part 1, Theorem 3 and M5. Theorem 3 (eq. (28)) states, for every method and every U* ∈ Ω*,

    ‖U_{k+1} − U*‖²_G ≤ ‖U_k − U*‖²_G − ρ(U_k)‖e(U_k)‖²,   G = I + (Mᵀ)⁻¹,      (28)

and M5's convergence proof (Theorem 4, eqs. (38)-(44)) rests on it. M = [[H, −Jᵀ], [J, 0]]
(eq. (19)) is not symmetric, so neither is G. :func:`theorem3_counterexample` searches the
smallest problems systematically (fewest variables n, then fewest equality rows m, then the
simplest integer data) for the first M5 iteration (eq. (26): Q = Mᵀ,
ρ = ‖e‖² / (eᵀMe + ‖Mᵀe‖²)) from U⁰ = 0 at which (28) fails, and verifies the failure in exact
rational arithmetic. The step of the proof that fails is the expansion (30):

    ‖v − ρw‖²_G = ‖v‖²_G − ρ(vᵀGw + wᵀGv) + ρ²wᵀGw,   v = U_k − U*, w = Qe(U_k),

which (30) writes with the cross term −2ρvᵀGw, i.e. as if vᵀGw = wᵀGv (G symmetric). With
GQ = I + Mᵀ, (32)-(36) bound vᵀGw = vᵀ(I+Mᵀ)e ≥ ‖e‖²; nothing bounds the other half,
wᵀGv = vᵀGᵀMᵀe = vᵀ(I + M⁻¹)Mᵀe. Since ρwᵀGw = ‖e‖² for M5, (28) holds exactly when
vᵀGw + wᵀGv ≥ 2‖e‖², and fails when wᵀGv is small enough. The search finds the smallest
counterexample at n = m = 1 (H = 1, J = 2, c = 1, rdot = 1, 0 ≤ x ≤ 1, U* = [1/2; 3/4]),
where (28) holds for k = 0 … 4 and fails at k = 5; G's symmetric part is positive definite
there (‖·‖_G is a norm), so the failure is the cross term's alone.

Part 2, M3's step length. The paper writes M3 (eq. (24)) as Q = I + M⁻¹ with
ρ = ‖e‖² / ‖(I+M⁻¹)e‖²_{I+M⁻¹}. rmpbench implements the literal reading (``rule_m3`` in
:mod:`rmpbench.plpe.methods`). Four readings are compiled here as PLPE methods for the
analysis only (registered as kernels, not in the solver registry, not in the default run):

- "M3-literal": ρ = ee / vᵀ(I+M⁻¹)v, v = (I+M⁻¹)e (rmpbench's rule, under this name),
- "M3-E47den":  ρ = ee / eᵀ(I+M⁻¹)e (E47's denominator, eq. (23)),
- "M3-Mnorm":   ρ = ee / vᵀMv, v = (I+M⁻¹)e (the M-"norm"; vᵀMv = v₁ᵀHv₁),
- "M3-2norm":   ρ = ee / vᵀv, v = (I+M⁻¹)e,

all with Q = I + M⁻¹, ee = ‖e‖². :func:`m3_readings` tracks the paper's two paths in closed
loop with each (and with E47, the paper's yardstick, and the other methods for the ranking of
Tables II and V), and :func:`m3_markdown` says which reading reproduces the paper's times.

``python -m rmpbench.fidelity [--quick]`` prints both sections.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from fractions import Fraction
from functools import cache
from typing import Any

import numpy as np
import pandas as pd
from numba import njit

from rmpbench.compiled.solver import CompiledSolver
from rmpbench.plpe.blocks import apply_M
from rmpbench.plpe.kernel import plpe_state, register_method
from rmpbench.plpe.linalg import dot
from rmpbench.plpe.methods import direction_i_plus_minv, rule_m3
from rmpbench.plpe.solver import PLPE_SPEC, describe
from rmpbench.problem import make_qp
from rmpbench.reference import ReferenceFailure, reference_qp
from rmpbench.report.paper import PAPER
from rmpbench.scenario import Scenario, load_scenario
from rmpbench.tracking import Trajectory, track

# ---------------------------------------------------------------------------------------------
# Part 1: Theorem 3 (eq. (28)) for M5 (eq. (26)), in exact arithmetic
# ---------------------------------------------------------------------------------------------

#: ω of eq. (18), exactly as rmpbench's float form uses it (1e10).
OMEGA = 10**10
#: The search follows M5 for iterations k = 0 … K−1 (exact arithmetic can follow it that far:
#: the fractions' sizes roughly triple per iteration, since ρ is a ratio of quadratics).
SEARCH_ITERATIONS = 10
#: Largest entry |·| of the integer data the search tries.
SEARCH_MAX_ENTRY = 2

Vector = list[Fraction]
Matrix = list[list[Fraction]]


def _frac_matrix(a) -> Matrix:
    return [[Fraction(v) for v in row] for row in a]


def _frac_vector(a) -> Vector:
    return [Fraction(v) for v in a]


def _mv(A: Matrix, x: Vector) -> Vector:
    return [sum((a * b for a, b in zip(row, x, strict=True)), Fraction(0)) for row in A]


def _dot(a: Vector, b: Vector) -> Fraction:
    return sum((x * y for x, y in zip(a, b, strict=True)), Fraction(0))


def _transpose(A: Matrix) -> Matrix:
    return [list(col) for col in zip(*A, strict=True)]


def _quad(v: Vector, A: Matrix, w: Vector) -> Fraction:
    """vᵀ A w."""
    return _dot(v, _mv(A, w))


def _solve(A: Matrix, B: Matrix) -> Matrix | None:
    """X with A X = B by exact Gauss-Jordan elimination (None when A is singular)."""
    n = len(A)
    rows = [list(A[i]) + list(B[i]) for i in range(n)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if rows[r][col] != 0), None)
        if pivot is None:
            return None
        rows[col], rows[pivot] = rows[pivot], rows[col]
        p = rows[col][col]
        rows[col] = [v / p for v in rows[col]]
        for r in range(n):
            if r != col and rows[r][col] != 0:
                f = rows[r][col]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[col], strict=True)]
    return [row[n:] for row in rows]


def _inverse(A: Matrix) -> Matrix | None:
    n = len(A)
    return _solve(A, [[Fraction(int(i == j)) for j in range(n)] for i in range(n)])


def _rank(A: Matrix) -> int:
    rows = [list(r) for r in A]
    rank, cols = 0, len(rows[0]) if rows else 0
    for col in range(cols):
        pivot = next((r for r in range(rank, len(rows)) if rows[r][col] != 0), None)
        if pivot is None:
            continue
        rows[rank], rows[pivot] = rows[pivot], rows[rank]
        for r in range(rank + 1, len(rows)):
            f = rows[r][col] / rows[rank][col]
            rows[r] = [a - f * b for a, b in zip(rows[r], rows[rank], strict=True)]
        rank += 1
    return rank


def exact_form(data: dict) -> dict:
    """M, q, U⁻, U⁺ of eqs. (18)-(19) as fractions, and G = I + (Mᵀ)⁻¹ of Theorem 3."""
    H, J = _frac_matrix(data["H"]), _frac_matrix(data["J"])
    n, m = len(H), len(J)
    N = n + m
    M = [[Fraction(0)] * N for _ in range(N)]
    for i in range(n):
        for j in range(n):
            M[i][j] = H[i][j]
        for r in range(m):
            M[i][n + r] = -J[r][i]
            M[n + r][i] = J[r][i]
    q = _frac_vector(data["c"]) + [-v for v in _frac_vector(data["rdot"])]
    lower = _frac_vector(data["lb"]) + [Fraction(-OMEGA)] * m
    upper = _frac_vector(data["ub"]) + [Fraction(OMEGA)] * m
    MTinv = _inverse(_transpose(M))
    if MTinv is None:
        raise ValueError("M is singular (J rank-deficient): G = I + (Mᵀ)⁻¹ does not exist")
    G = [[MTinv[i][j] + (1 if i == j else 0) for j in range(N)] for i in range(N)]
    return {"M": M, "q": q, "lower": lower, "upper": upper, "G": G, "n": n, "m": m}


def exact_error(form: dict, U: Vector) -> Vector:
    """e(U) = U − P_Ω(U − (MU + q)) (eq. (29)), exactly."""
    MU = _mv(form["M"], U)
    return [
        u - min(max(u - (a + b), lo), hi)
        for u, a, b, lo, hi in zip(U, MU, form["q"], form["lower"], form["upper"], strict=True)
    ]


def exact_m5_rule(form: dict, e: Vector) -> tuple[Vector, Fraction]:
    """(Q e, ρ) of M5 (eq. (26)): Q = Mᵀ, ρ = ‖e‖² / ‖e‖²_{M(I+Mᵀ)} = ‖e‖² / (eᵀMe + ‖Mᵀe‖²)."""
    M = form["M"]
    w = _mv(_transpose(M), e)
    ee = _dot(e, e)
    return w, ee / (_quad(e, M, e) + _dot(w, w))


def exact_optimum(data: dict) -> dict:
    """The exact optimum U* = [x*; ς*] of integer (or rational) data, with its bound
    multipliers, from the active set of :func:`rmpbench.reference.reference_qp`, solved and
    verified (the four KKT conditions, eqs. (12)-(16)) in exact arithmetic.

    Returns a dict with x, dual, z_lower, z_upper, U (fractions), ``kkt_exact`` (True when
    every condition holds exactly) and ``unique`` (the rows of J and the unit rows of every
    bound x* lies on, active or not, linearly independent: with H positive definite, x*,
    ς* and ℘± are then unique).
    """
    qp = _float_qp(data)
    ref = reference_qp(qp)
    H, J = _frac_matrix(data["H"]), _frac_matrix(data["J"])
    c, rdot = _frac_vector(data["c"]), _frac_vector(data["rdot"])
    lb, ub = _frac_vector(data["lb"]), _frac_vector(data["ub"])
    n, m = len(H), len(J)
    lower = [bool(v) for v in ref.active_lower]
    upper = [bool(v) and not lower[i] for i, v in enumerate(ref.active_upper)]
    fixed = [i for i in range(n) if lower[i] or upper[i]]
    free = [i for i in range(n) if i not in fixed]
    x = [Fraction(0)] * n
    for i in fixed:
        x[i] = lb[i] if lower[i] else ub[i]
    nf = len(free)
    # KKT on the active set: [[H_ff, −J_fᵀ], [J_f, 0]] [x_f; ς] = [−c_f − H_fF x_F; rdot − J_F x_F]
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
    sol = _solve(K, [[v] for v in rhs])
    if sol is None:
        raise ValueError("the KKT system on the reference's active set is singular")
    for a, i in enumerate(free):
        x[i] = sol[a][0]
    dual = [sol[nf + r][0] for r in range(m)]
    # Hx + c − Jᵀς = ℘⁻ − ℘⁺ (eq. (15))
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
    # every bound x* touches, strongly or weakly active, enters the independence check
    touching = [i for i in range(n) if x[i] == lb[i] or x[i] == ub[i]]
    rows = [list(row) for row in J] + [[Fraction(int(j == i)) for j in range(n)] for i in touching]
    unique = _rank(rows) == len(rows)
    return {
        "x": x,
        "dual": dual,
        "z_lower": z_lower,
        "z_upper": z_upper,
        "U": x + dual,
        "kkt": kkt,
        "kkt_exact": all(kkt.values()),
        "unique": unique,
    }


def _float_qp(data: dict):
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
        ee = _dot(e, e)
        if ee == 0:
            break
        w, rho = exact_m5_rule(form, e)
        U_next = [u - rho * d for u, d in zip(U, w, strict=True)]
        v0 = [a - b for a, b in zip(U, Ustar, strict=True)]
        v1 = [a - b for a, b in zip(U_next, Ustar, strict=True)]
        before, after = _quad(v0, G, v0), _quad(v1, G, v1)
        vGw, wGv, wGw = _quad(v0, G, w), _quad(w, G, v0), _quad(w, G, w)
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


def _ordered_values(b: int) -> list[int]:
    """0, 1, −1, 2, −2, …, b, −b: the order in which the search tries integer entries."""
    return [0] + [s * v for v in range(1, b + 1) for s in (1, -1)]


def complexity(data: dict) -> tuple:
    """The search's order on data of one (n, m) class: largest |entry|, then the sum of
    |entries|, then the number of negative entries (all of H, J, c, rdot, lb, ub)."""
    flat = [
        int(v)
        for key in ("H", "J", "c", "rdot", "lb", "ub")
        for v in np.ravel(np.array(data[key], dtype=object))
    ]
    return (max(abs(v) for v in flat), sum(abs(v) for v in flat), sum(v < 0 for v in flat))


def candidates(n: int, m: int, b: int) -> list[dict]:
    """Every problem of the (n, m) class with integer entries of |·| ≤ b, in the search's
    order (:func:`complexity`, then the order of :func:`_ordered_values`):

    H symmetric positive definite, J of full row rank m, c and rdot free, bounds
    lb ≤ 0 ≤ ub with lb < ub (as the paper's ζ⁻ ≤ 0 ≤ ζ⁺ of eq. (10)); a problem without a
    feasible point is dropped later (its reference fails).
    """
    vals = _ordered_values(b)
    Hs = []
    for diag in itertools.product([v for v in vals if v > 0], repeat=n):
        for off in itertools.product(vals, repeat=n * (n - 1) // 2):
            H = np.diag(np.array(diag, dtype=float))
            it = iter(off)
            for i in range(n):
                for j in range(i + 1, n):
                    H[i, j] = H[j, i] = next(it)
            if np.all(np.linalg.eigvalsh(H) > 1e-9):
                Hs.append(H.astype(int).tolist())
    Js = []
    for flat in itertools.product(vals, repeat=m * n):
        J = np.array(flat, dtype=float).reshape(m, n)
        if np.linalg.matrix_rank(J) == m:
            Js.append(J.astype(int).tolist())
    boxes = [(lo, hi) for lo in vals if lo <= 0 for hi in vals if hi >= 0 and lo < hi]
    out = []
    for H, J, c, rdot, box in itertools.product(
        Hs,
        Js,
        itertools.product(vals, repeat=n),
        itertools.product(vals, repeat=m),
        itertools.product(boxes, repeat=n),
    ):
        out.append(
            {
                "H": H,
                "J": J,
                "c": list(c),
                "rdot": list(rdot),
                "lb": [lo for lo, _ in box],
                "ub": [hi for _, hi in box],
            }
        )
    out.sort(key=complexity)  # stable: ties keep the order of _ordered_values
    return out


def first_failure(data: dict, iterations: int = SEARCH_ITERATIONS) -> dict | None:
    """Check (28) along M5 from U⁰ = 0 for one problem, in exact arithmetic; None when the
    problem is outside the search space (infeasible, or U* not unique), else a dict with
    ``k`` (the first failing iteration, None when (28) holds at every checked iteration),
    the exact optimum and the exact rows up to the failure."""
    try:
        opt = exact_optimum(data)
    except (ReferenceFailure, ValueError):
        return None
    if not (opt["unique"] and opt["kkt_exact"]):
        return None
    rows = exact_m5_trace(data, opt["U"], iterations)
    failed = [r["k"] for r in rows if not r["holds"]]
    return {"k": failed[0] if failed else None, "optimum": opt, "rows": rows}


def search_class(
    n: int,
    m: int,
    *,
    max_entry: int = SEARCH_MAX_ENTRY,
    iterations: int = SEARCH_ITERATIONS,
    before: tuple | None = None,
) -> tuple[dict | None, int]:
    """The first problem of class (n, m) (in the order of :func:`candidates` with entries up
    to ``max_entry``) at which (28) fails for M5 within ``iterations`` iterations, with its
    data under "data"; or None. ``before``: only data of :func:`complexity` below it.
    Returns (hit or None, number of problems checked)."""
    checked = 0
    for data in candidates(n, m, max_entry):
        if before is not None and complexity(data) >= before:
            break
        res = first_failure(data, iterations)
        if res is None:
            continue
        checked += 1
        if res["k"] is not None:
            return dict(res, data=data), checked
    return None, checked


@cache
def _search(max_n: int, max_entry: int, iterations: int):
    log = []
    for n in range(1, max_n + 1):
        for m in range(1, n + 1):
            hit, checked = search_class(n, m, max_entry=max_entry, iterations=iterations)
            log.append({"n": n, "m": m, "checked": checked, "found": hit is not None})
            if hit is not None:
                return hit, log
    return None, log


def theorem3_counterexample(
    max_n: int = 3, max_entry: int = SEARCH_MAX_ENTRY, iterations: int = SEARCH_ITERATIONS
) -> dict:
    """The smallest problem at which (28) fails for M5, verified in exact arithmetic.

    The search: classes (n, m) in the order n = 1, 2, …, ``max_n``, m = 1 … n; in each, the
    problems of :func:`candidates` (integer entries up to ``max_entry``) in order of
    :func:`complexity`, restricted to problems with a unique optimum U* (see
    :func:`exact_optimum`); for each, M5 from U⁰ = 0 for ``iterations`` iterations in exact
    rational arithmetic. The first problem with a failure is returned.

    Returns a dict: n, m, data (H, J, c, rdot, lb, ub as integers), U_star (fractions) and
    U_star_float, optimum (exact KKT solution and checks), failing_iteration k, rows (one
    per iteration 0 … k, see :func:`exact_m5_trace`, with floats of each quantity under
    "float"), G (fractions), G_sym_min_eigenvalue, G_asym (G − Gᵀ), and search (the log of
    classes tried and the search's settings).
    """
    hit, log = _search(max_n, max_entry, iterations)
    if hit is None:
        raise RuntimeError(f"no failure of (28) found up to n = {max_n}, |entries| ≤ {max_entry}")
    data = hit["data"]
    opt = hit["optimum"]
    rows = [dict(r) for r in hit["rows"]]  # the search's result is cached: copy
    form = exact_form(data)
    G = form["G"]
    Gf = np.array([[float(v) for v in row] for row in G])
    for r in rows:
        r["float"] = {"U": [float(v) for v in r["U"]], "U_next": [float(v) for v in r["U_next"]]}
        r["float"] |= {
            key: float(r[key])
            for key in (
                "ee",
                "rho",
                "before",
                "after",
                "decrease",
                "bound",
                "vGw",
                "wGv",
                "rho_wGw",
                "paper30",
            )
        }
    return {
        "n": len(data["H"]),
        "m": len(data["J"]),
        "data": data,
        "U_star": opt["U"],
        "U_star_float": [float(v) for v in opt["U"]],
        "optimum": opt,
        "failing_iteration": rows[-1]["k"],
        "rows": rows,
        "G": G,
        "G_float": Gf.tolist(),
        "G_sym_min_eigenvalue": float(np.min(np.linalg.eigvalsh(0.5 * (Gf + Gf.T)))),
        "G_asym": [[G[i][j] - G[j][i] for j in range(len(G))] for i in range(len(G))],
        "search": {
            "log": log,
            "max_n": max_n,
            "max_entry": max_entry,
            "iterations": iterations,
            "complexity": complexity(data),
        },
    }


def _fmt(x: Fraction, width: int = 24) -> str:
    s = str(x)
    return f"{s} (≈ {float(x):.6g})" if len(s) <= width else f"{float(x):.10g}"


def _num(x: Fraction, width: int = 24) -> str:
    s = str(x)
    return s if len(s) <= width else f"{float(x):.10g}"


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _mat(A) -> str:
    return "[" + ", ".join(_vec(row) for row in A) + "]"


def counterexample_markdown(result: dict) -> str:
    """The counterexample as a Markdown section: the problem, a table of (28) along M5's
    iterations, and a paragraph on the expansion (30)."""
    d = result["data"]
    k = result["failing_iteration"]
    last = result["rows"][-1]
    s = result["search"]
    lines = [
        "## Theorem 3 (eq. (28)) fails for M5: the smallest counterexample\n",
        f"Search: n = 1, 2, …, m = 1 … n; integer data with |entries| ≤ {s['max_entry']}, "
        "H SPD, J of full row rank, lb ≤ 0 ≤ ub, in order of (largest |entry|, sum of "
        "|entries|, negative entries); problems with a unique optimum U* only; M5 (eq. (26)) "
        f"from U⁰ = 0 for {s['iterations']} iterations, checked in exact rational "
        "arithmetic. "
        + "; ".join(
            f"(n, m) = ({r['n']}, {r['m']}): {r['checked']} problems, "
            + ("failure found" if r["found"] else "no failure")
            for r in s["log"]
        )
        + ".\n",
        f"Problem (n = {result['n']}, m = {result['m']}): H = {d['H']}, J = {d['J']}, "
        f"c = {d['c']}, rdot = {d['rdot']}, lb = {d['lb']}, ub = {d['ub']}. "
        f"Exact optimum U* = [x*; ς*] = {_vec(result['U_star'])} (KKT verified exactly, "
        f"unique). G = I + (Mᵀ)⁻¹ = {_mat(result['G'])}; the "
        f"smallest eigenvalue of its symmetric part is {result['G_sym_min_eigenvalue']:.6g} "
        "(so ‖·‖_G is a norm here: the failure is not that of an indefinite G).\n",
        "| k | ‖U_k − U*‖²_G | ρ‖e(U_k)‖² | left of (28): ‖U_{k+1} − U*‖²_G "
        "| right of (28): ‖U_k − U*‖²_G − ρ‖e‖² | (28) |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['k']} | {_fmt(r['before'])} | {_fmt(r['decrease'])} | {_fmt(r['after'])} "
            f"| {_fmt(r['bound'])} | {'holds' if r['holds'] else '**fails**'} |"
        )
    ee = last["ee"]
    lines += [
        "",
        "The iterates (exact; long fractions shown as floats): "
        + ", ".join(f"U_{r['k']} = {_vec(r['U'])}" for r in result["rows"])
        + f", U_{k + 1} = {_vec(last['U_next'])}; ρ = "
        + ", ".join(_num(r["rho"]) for r in result["rows"])
        + ".\n",
        "**Where the proof needs a symmetric G.** With v = U_k − U* and w = Qe(U_k) = Mᵀe, "
        "‖v − ρw‖²_G = ‖v‖²_G − ρ(vᵀGw + wᵀGv) + ρ²wᵀGw. Expansion (30) writes the cross "
        "term as −2ρvᵀGw, which takes vᵀGw = wᵀGv, i.e. G = Gᵀ; but G − Gᵀ = "
        f"{_mat(result['G_asym'])} ≠ 0. The proof then bounds "
        "vᵀGw = vᵀ(I + Mᵀ)e ≥ ‖e‖² (GQ = I + Mᵀ and (32)-(36)) and uses ρwᵀGw = ‖e‖², so "
        "(28) holds exactly when vᵀGw + wᵀGv ≥ 2‖e‖² (ρwᵀGw = ‖e‖² is right: a quadratic "
        "form sees only G's symmetric part, so the cross term is the one step that needs "
        "G = Gᵀ); nothing bounds wᵀGv = "
        f"vᵀ(I + M⁻¹)Mᵀe. At k = {k}: ‖e‖² = {_fmt(ee)}, vᵀGw = {_fmt(last['vGw'])} "
        f"(≥ ‖e‖², as (36) says), wᵀGv = {_fmt(last['wGv'])}, so vᵀGw + wᵀGv = "
        f"{_fmt(last['vGw'] + last['wGv'])} < 2‖e‖² = {_fmt(2 * ee)}. The paper's right-hand "
        f"side of (30) is {_fmt(last['paper30'])} ≤ {_fmt(last['bound'])} (the bound (28) "
        f"needs); the true value is larger by ρvᵀ(G − Gᵀ)w = "
        f"{_fmt(last['after'] - last['paper30'])}, giving {_fmt(last['after'])} > "
        f"{_fmt(last['bound'])}.\n",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Part 2: M3's readings (eq. (24))
# ---------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def rule_m3_e47den(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) with E47's denominator (23): Q = I + M⁻¹, ρ = ee / eᵀ(I+M⁻¹)e."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    return ee / (ee + dot(e, t1, n + m))


@njit(cache=True, inline="always")
def rule_m3_mnorm(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) in the M-"norm": Q = I + M⁻¹, ρ = ee / vᵀMv, v = (I+M⁻¹)e (vᵀMv = v₁ᵀHv₁)."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    apply_M(H, J, n, m, d, t1, h_identity)
    return ee / dot(d, t1, n + m)


@njit(cache=True, inline="always")
def rule_m3_2norm(H, J, n, m, F, e, ee, d, t1, t2, h_identity):
    """(24) in the 2-norm: Q = I + M⁻¹, ρ = ee / vᵀv, v = (I+M⁻¹)e."""
    direction_i_plus_minv(J, n, m, F, e, d, t1, t2, h_identity)
    return ee / dot(d, d, n + m)


#: reading name → its (Q, ρ) rule; "M3-literal" is rmpbench's M3 rule itself.
M3_READINGS = {
    "M3-literal": rule_m3,
    "M3-E47den": rule_m3_e47den,
    "M3-Mnorm": rule_m3_mnorm,
    "M3-2norm": rule_m3_2norm,
}

#: What each reading's denominator is, for the tables.
M3_DENOMINATORS = {
    "M3-literal": "vᵀ(I+M⁻¹)v",
    "M3-E47den": "eᵀ(I+M⁻¹)e",
    "M3-Mnorm": "vᵀMv",
    "M3-2norm": "vᵀv",
}

if __name__ != "__main__":  # run as a script, the module re-imports itself (see the end)
    for _name, _rule in M3_READINGS.items():
        register_method(_name, _rule, module="rmpbench.fidelity", need_minv=True)


def reading_solver(name: str) -> CompiledSolver:
    """The CompiledSolver of M3 reading ``name`` (not registered: analysis only)."""
    if name not in M3_READINGS:
        raise ValueError(f"reading: unknown M3 reading {name!r}; valid: {', '.join(M3_READINGS)}")

    def make_state(n, m, settings, H=None, warm=True):
        return plpe_state(
            name, n, m, settings, h_identity=H is None, trace=settings.get("trace"), warm=warm
        )

    return CompiledSolver(name, "plpe", PLPE_SPEC, make_state, describe)


#: The methods timed for the ranking besides the readings (the paper's other five).
OTHERS = ("94LVI", "E47", "M4", "M5", "M6")
PAPER_PATHS = ("four_petals", "five_star")
PRESETS = ("paper", "high")


def _track(sc: Scenario, method: str, preset: str, max_steps: int | None) -> Trajectory:
    solver = reading_solver(method) if method in M3_READINGS else method
    return track(sc, solver, preset=preset, max_steps=max_steps)


#: Short runs are repeated beyond ``repeats`` until this much time [s] has been timed (or
#: :data:`MAX_RUNS` runs): a millisecond run is at the mercy of whatever else runs.
MIN_TIMED = 1.0
MAX_RUNS = 41


def _timed(sc: Scenario, method: str, preset: str, repeats: int) -> tuple[Trajectory, float, int]:
    """Warm up with a 20-step run (compiles, or loads from numba's cache), then ``repeats``
    full runs, more while they add up to under :data:`MIN_TIMED`; the last trajectory, the
    median time [s] and the number of timed runs."""
    _track(sc, method, preset, 20)
    times, traj = [], None
    while len(times) < repeats or (sum(times) < MIN_TIMED and len(times) < MAX_RUNS):
        traj = _track(sc, method, preset, None)
        times.append(traj.total_time)
    return traj, float(np.median(times)), len(times)


def m3_readings(
    quick: bool = False, *, repeats: int = 3, presets=PRESETS, progress=None
) -> pd.DataFrame:
    """Closed-loop tracking of four_petals and five_star (τ = 1 ms; quick: 10 ms) at presets
    "paper" and "high" with each M3 reading, E47 and the paper's other methods.

    One row per (scenario, preset, method): kind ("reading" or "method"), denominator (of
    ρ, for a reading), total_iterations, iterations_mean, failed_steps, time_s (median of
    ``repeats`` runs after a warm-up, more for short runs: see :data:`MIN_TIMED`), runs (how
    many were timed), time_vs_E47 (time over E47's on the same path and
    preset), drift_norm ‖θ(T) − θ(0)‖ [rad] and max_position_error [m].
    """
    rows = []
    for name in PAPER_PATHS:
        sc = load_scenario(name, **({"tau": 0.01} if quick else {}))
        for preset in presets:
            block = []
            for method in (*M3_READINGS, *OTHERS):
                if progress:
                    progress(f"{name} {preset} {method}")
                traj, seconds, runs = _timed(sc, method, preset, repeats)
                m = traj.metrics()
                block.append(
                    {
                        "scenario": name,
                        "tau_ms": 1e3 * sc.tau,
                        "preset": preset,
                        "method": method,
                        "kind": "reading" if method in M3_READINGS else "method",
                        "denominator": M3_DENOMINATORS.get(method, ""),
                        "total_iterations": int(np.sum(traj.iterations[traj.iterations >= 0])),
                        "iterations_mean": m["iterations_mean"],
                        "failed_steps": m["failed_steps"],
                        "time_s": seconds,
                        "runs": runs,
                        "drift_norm": m["drift_norm"],
                        "max_position_error": m["max_position_error"],
                    }
                )
            e47 = next(r["time_s"] for r in block if r["method"] == "E47")
            for r in block:
                r["time_vs_E47"] = r["time_s"] / e47
            rows += block
    return pd.DataFrame(rows)


def paper_times() -> dict[str, dict[str, float]]:
    """The paper's mean compute time [s] per method: Table II (four_petals), Table V
    (five_star)."""
    return {
        name: {method: float(np.mean(runs)) for method, runs in PAPER[name][0].items()}
        for name in PAPER_PATHS
    }


def _order(times: dict[str, float]) -> list[str]:
    return sorted(times, key=lambda k: times[k])


def m3_ranking(df: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, preset, reading): the six methods' order by time with that reading in
    M3's place, M3's rank in it (1 = fastest), M3's time over E47's, and the paper's."""
    paper = paper_times()
    rows = []
    for (name, preset), block in df.groupby(["scenario", "preset"], sort=False):
        t = dict(zip(block.method, block.time_s, strict=True))
        ref = paper[name]
        ref_order = _order(ref)
        for reading in M3_READINGS:
            if reading not in t:
                continue
            times = {m: t[m] for m in OTHERS if m in t} | {"M3": t[reading]}
            order = _order(times)
            rows.append(
                {
                    "scenario": name,
                    "preset": preset,
                    "reading": reading,
                    "M3_rank": order.index("M3") + 1,
                    "paper_M3_rank": ref_order.index("M3") + 1,
                    "M3_vs_E47": times["M3"] / times["E47"],
                    "paper_M3_vs_E47": ref["M3"] / ref["E47"],
                    "order": " < ".join(order),
                    "paper_order": " < ".join(ref_order),
                    "same_order": order == ref_order,
                }
            )
    return pd.DataFrame(rows)


#: A reading reproduces the paper when M3 takes the paper's place in the ranking on both
#: paths and its time over E47's is within this factor of the paper's on both.
RATIO_FACTOR = 2.0


def m3_conclusion(df: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Per preset: the readings that reproduce the paper (see :data:`RATIO_FACTOR`), those
    that put M3 in the paper's place on both paths, and the one whose M3/E47 ratios are
    closest to the paper's (mean |log ratio| over the paths)."""
    rank = m3_ranking(df)
    out = {}
    for preset, block in rank.groupby("preset", sort=False):
        ok, distance = [], {}
        for reading, sub in block.groupby("reading", sort=False):
            log_err = np.abs(np.log(sub.M3_vs_E47 / sub.paper_M3_vs_E47))
            distance[reading] = float(np.mean(log_err))
            if (sub.M3_rank == sub.paper_M3_rank).all() and (log_err <= np.log(RATIO_FACTOR)).all():
                ok.append(reading)
        last = [
            r
            for r, sub in block.groupby("reading", sort=False)
            if (sub.M3_rank == sub.paper_M3_rank).all()
        ]
        out[preset] = {
            "reproduces": ok,
            "rank_as_paper": last,
            "closest": min(distance, key=lambda k: distance[k]),
            "distance": distance,
        }
    return out


def m3_markdown(df: pd.DataFrame) -> str:
    """M3's readings as a Markdown section: the measurements, the ranking against Tables II
    and V, and the conclusion, all computed from ``df`` (see :func:`m3_readings`)."""
    rank = m3_ranking(df)
    concl = m3_conclusion(df)
    tau = ", ".join(f"{v:g}" for v in sorted(df.tau_ms.unique()))
    shown = df[
        [
            "scenario",
            "preset",
            "method",
            "denominator",
            "total_iterations",
            "iterations_mean",
            "failed_steps",
            "time_s",
            "runs",
            "time_vs_E47",
            "drift_norm",
            "max_position_error",
        ]
    ]
    parts = [
        "## M3's step length (eq. (24)): four readings against Tables II and V\n",
        "Eq. (24): Q = I + M⁻¹, ρ = ‖e‖² / ‖(I+M⁻¹)e‖²_{I+M⁻¹}. Readings of the denominator "
        "(v = (I+M⁻¹)e): "
        + "; ".join(f"{k}: {v}" for k, v in M3_DENOMINATORS.items())
        + f". Closed loop in the compiled tier, τ = {tau} ms, warm-started; time_s is the "
        f"median of `runs` timed runs after a warm-up (at least 3; short runs are repeated "
        f"until {MIN_TIMED:g} s is timed, at most {MAX_RUNS}); time_vs_E47 is the time over "
        "E47's on the same path and preset. Preset paper stops at ‖e‖₂ ≤ 1e-3 (Algorithm 1), high "
        "at 1e-10.\n",
        shown.to_markdown(index=False, floatfmt=".4g") + "\n",
        "Ranking by time (M3 = the reading; paper: mean of Tables II and V's five runs):\n",
        rank.to_markdown(index=False, floatfmt=".3g") + "\n",
    ]
    sentences = []
    for preset, c in concl.items():
        sub = rank[rank.preset == preset]
        closest = c["closest"]
        ratios = ", ".join(
            f"{r.scenario} {r.M3_vs_E47:.3g}× (paper {r.paper_M3_vs_E47:.3g}×, rank "
            f"{r.M3_rank} of 6)"
            for r in sub[sub.reading == closest].itertuples()
        )
        if c["reproduces"]:
            head = f"At preset {preset}, {', '.join(c['reproduces'])} reproduce(s) the paper"
        else:
            head = f"At preset {preset}, no reading reproduces the paper"
        same = sub[sub.same_order]
        order_note = (
            "the full order of the six matches the paper's for "
            + ", ".join(f"{r.reading} on {r.scenario}" for r in same.itertuples())
            if len(same)
            else "the full order of the six matches the paper's for no reading and path"
        )
        place = ", ".join(c["rank_as_paper"]) or "no reading"
        sentences.append(
            f"{head} (M3 in the paper's place, {sub.paper_M3_rank.iloc[0]} of 6, on both "
            f"paths and M3/E47 within {RATIO_FACTOR:g}× of the paper's on both). M3 takes "
            f"the paper's place on both paths with {place}; the closest in M3/E47 is "
            f"{closest}: {ratios}; {order_note}."
        )
    parts.append("**Conclusion.** " + " ".join(sentences) + "\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    """``python -m rmpbench.fidelity [--quick]``: print both sections."""
    parser = argparse.ArgumentParser(prog="python -m rmpbench.fidelity", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="τ = 10 ms for the M3 study")
    parser.add_argument("--csv", help="also write the M3 table to this CSV file")
    args = parser.parse_args(argv)
    print(counterexample_markdown(theorem3_counterexample()))
    start = time.perf_counter()
    df = m3_readings(args.quick, progress=lambda s: print(f"  … {s}", file=sys.stderr))
    elapsed = time.perf_counter() - start
    if args.csv:
        df.to_csv(args.csv, index=False)
    print(m3_markdown(df))
    print(f"(M3 study: {elapsed:.0f} s wall{', quick' if args.quick else ''})")
    return 0


if __name__ == "__main__":
    from rmpbench.fidelity import main as _main  # the importable module registers the kernels

    raise SystemExit(_main())
