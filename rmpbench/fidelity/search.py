"""The search for the smallest counterexample to Theorem 3 (eq. (28)) for M5: candidate
problems of integer data in order of simplicity, M5 followed from U⁰ = 0 in exact arithmetic
(:mod:`rmpbench.fidelity.theorem3`), the first failure returned."""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np

from rmpbench.fidelity.theorem3 import exact_form, exact_m5_trace, exact_optimum
from rmpbench.reference import ReferenceFailure

#: The search follows M5 for iterations k = 0 … K−1 (exact arithmetic can follow it that far:
#: the fractions' sizes roughly triple per iteration, since ρ is a ratio of quadratics).
SEARCH_ITERATIONS = 10
#: Largest entry |·| of the integer data the search tries.
SEARCH_MAX_ENTRY = 2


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
    """(first hit or None, log of the classes tried) of the search (cached: it is slow)."""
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
    rows = [_with_floats(r) for r in hit["rows"]]  # the search's result is cached: copies
    G = exact_form(data)["G"]
    Gf = np.array([[float(v) for v in row] for row in G])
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


#: The exact quantities of a row of :func:`exact_m5_trace` that are also given as floats.
FLOAT_KEYS = (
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


def _with_floats(row: dict) -> dict:
    """A copy of a row of :func:`exact_m5_trace` with floats of its quantities under "float"
    (U, U_next and :data:`FLOAT_KEYS`)."""
    out = dict(row)
    out["float"] = {"U": [float(v) for v in row["U"]], "U_next": [float(v) for v in row["U_next"]]}
    out["float"] |= {key: float(row[key]) for key in FLOAT_KEYS}
    return out
