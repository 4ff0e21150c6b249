"""rmpbench.fidelity against independent computations: exact arithmetic, KKT, dense numpy."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pandas as pd
import pytest

from rmpbench import fidelity
from rmpbench.plpe.blocks import factorize, workspace
from rmpbench.plpe.core import residual
from rmpbench.plpe.form import plpe_form
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.registry import available_solvers
from rmpbench.sample_problems import random_qps, rmp_qps
from rmpbench.scenario import load_scenario
from rmpbench.tracking import track

# --- an independent exact M5 (eq. (26)) and G-"norm" (eq. (28)), written from the paper ------


def _matrix(data):
    """M of eq. (19), q, U⁻, U⁺ of eq. (18) as fractions (ω = 1e10)."""
    H, J = data["H"], data["J"]
    n, m = len(H), len(J)
    M = [[Fraction(0)] * (n + m) for _ in range(n + m)]
    for i in range(n):
        for j in range(n):
            M[i][j] = Fraction(H[i][j])
        for r in range(m):
            M[i][n + r] = Fraction(-J[r][i])
            M[n + r][i] = Fraction(J[r][i])
    q = [Fraction(v) for v in data["c"]] + [Fraction(-v) for v in data["rdot"]]
    lo = [Fraction(v) for v in data["lb"]] + [Fraction(-(10**10))] * m
    hi = [Fraction(v) for v in data["ub"]] + [Fraction(10**10)] * m
    return M, q, lo, hi


def _inv(A):
    """A⁻¹ by the adjugate (cofactors), a different route from the module's elimination."""

    def det(B):
        if len(B) == 1:
            return B[0][0]
        return sum(
            (-1) ** j * B[0][j] * det([row[:j] + row[j + 1 :] for row in B[1:]])
            for j in range(len(B))
        )

    N = len(A)
    d = det(A)
    cof = [
        [
            (-1) ** (i + j) * det([r[:j] + r[j + 1 :] for k, r in enumerate(A) if k != i])
            if N > 1
            else Fraction(1)
            for j in range(N)
        ]
        for i in range(N)
    ]
    return [[cof[j][i] / d for j in range(N)] for i in range(N)]


def _gnorm2(G, v):
    return sum(v[i] * G[i][j] * v[j] for i in range(len(v)) for j in range(len(v)))


def _independent_m5(data, Ustar, iterations):
    """[(‖U_k − U*‖²_G, ρ‖e‖², ‖U_{k+1} − U*‖²_G)] along M5 from U⁰ = 0, exactly."""
    M, q, lo, hi = _matrix(data)
    N = len(M)
    MT = [[M[j][i] for j in range(N)] for i in range(N)]
    MTinv = _inv(MT)
    G = [[MTinv[i][j] + (1 if i == j else 0) for j in range(N)] for i in range(N)]
    U = [Fraction(0)] * N
    out = []
    for _ in range(iterations):
        MU = [sum(M[i][j] * U[j] for j in range(N)) for i in range(N)]
        e = [U[i] - min(max(U[i] - MU[i] - q[i], lo[i]), hi[i]) for i in range(N)]
        ee = sum(x * x for x in e)
        if ee == 0:
            break
        w = [sum(MT[i][j] * e[j] for j in range(N)) for i in range(N)]
        eMe = sum(e[i] * M[i][j] * e[j] for i in range(N) for j in range(N))
        rho = ee / (eMe + sum(x * x for x in w))
        U_next = [U[i] - rho * w[i] for i in range(N)]
        before = _gnorm2(G, [U[i] - Ustar[i] for i in range(N)])
        after = _gnorm2(G, [U_next[i] - Ustar[i] for i in range(N)])
        out.append((before, rho * ee, after))
        U = U_next
    return out


@pytest.fixture(scope="module")
def example():
    return fidelity.theorem3_counterexample()


def test_counterexample_violates_eq_28_exactly_at_the_stated_iteration(example):
    k = example["failing_iteration"]
    steps = _independent_m5(example["data"], example["U_star"], k + 1)
    assert len(steps) == k + 1
    for i, (before, decrease, after) in enumerate(steps):
        row = example["rows"][i]
        assert isinstance(row["after"], Fraction)
        assert (row["before"], row["decrease"], row["after"]) == (before, decrease, after)
        if i < k:
            assert after <= before - decrease, i
        else:
            assert after > before - decrease
    assert [r["holds"] for r in example["rows"]] == [True] * k + [False]
    # the floats agree with the fractions
    last = example["rows"][-1]
    assert last["float"]["after"] == pytest.approx(float(last["after"]))
    assert last["float"]["bound"] == pytest.approx(float(last["bound"]))


def test_counterexample_optimum_satisfies_kkt_exactly_and_is_unique(example):
    d = example["data"]
    n, m = example["n"], example["m"]
    x, dual = example["U_star"][:n], example["U_star"][n:]
    H, J = d["H"], d["J"]
    for r in range(m):
        assert sum(J[r][i] * x[i] for i in range(n)) == d["rdot"][r]
    z = [
        sum(H[i][j] * x[j] for j in range(n)) + d["c"][i] - sum(J[r][i] * dual[r] for r in range(m))
        for i in range(n)
    ]
    for i in range(n):
        assert d["lb"][i] <= x[i] <= d["ub"][i]
        if d["lb"][i] < x[i] < d["ub"][i]:
            assert z[i] == 0  # stationarity with no bound multiplier
        elif x[i] == d["lb"][i]:
            assert z[i] >= 0  # ℘⁻ ≥ 0
        else:
            assert z[i] <= 0  # ℘⁺ ≥ 0
    # e(U*) = 0 exactly (Theorem 2)
    M, q, lo, hi = _matrix(d)
    U = example["U_star"]
    N = n + m
    MU = [sum(M[i][j] * U[j] for j in range(N)) for i in range(N)]
    assert all(U[i] == min(max(U[i] - MU[i] - q[i], lo[i]), hi[i]) for i in range(N))
    # and it is the verified float reference
    qp = make_qp(*(np.array(d[k], dtype=float) for k in ("H", "c", "J", "rdot", "lb", "ub")))
    assert np.allclose(reference_qp(qp).U, example["U_star_float"], atol=1e-12)
    # unique: no bound touched at x* (then ς* = J⁻ᵀ-determined) or LICQ (checked by the module)
    assert example["optimum"]["unique"]


def test_counterexample_is_minimal_in_the_search_space(example):
    n, m = example["n"], example["m"]
    s = example["search"]
    smaller = [(a, b) for a in range(1, n + 1) for b in range(1, a + 1) if (a, b) < (n, m)]
    for a, b in smaller:
        hit, _ = fidelity.search_class(a, b, max_entry=s["max_entry"], iterations=s["iterations"])
        assert hit is None, (a, b)
    # within the class, every simpler problem with a unique optimum holds for all checked
    # iterations, by the independent exact iteration
    checked = 0
    for data in fidelity.candidates(n, m, s["max_entry"]):
        if fidelity.complexity(data) >= s["complexity"]:
            break
        try:
            opt = fidelity.exact_optimum(data)
        except Exception:
            continue
        if not opt["unique"]:
            continue
        checked += 1
        for before, decrease, after in _independent_m5(data, opt["U"], s["iterations"]):
            assert after <= before - decrease, data
    assert checked >= 10
    hit, _ = fidelity.search_class(n, m, max_entry=s["max_entry"], before=s["complexity"])
    assert hit is None


def test_expansion_30_cross_term_is_what_breaks(example):
    last = example["rows"][-1]
    G = example["G"]
    N = len(G)
    v = [a - b for a, b in zip(last["U"], example["U_star"], strict=True)]
    rho = last["rho"]
    w = [(u - un) / rho for u, un in zip(last["U"], last["U_next"], strict=True)]  # w = Qe
    asym = sum(v[i] * (G[i][j] - G[j][i]) * w[j] for i in range(N) for j in range(N))
    assert asym != 0
    assert last["after"] - last["paper30"] == rho * asym
    # the paper's (30) would satisfy (28); the inequality (36) the proof uses holds
    assert last["paper30"] <= last["bound"]
    assert last["vGw"] >= last["ee"]
    assert last["rho_wGw"] == last["ee"]  # ρ eᵀQᵀGQe = ‖e‖² for M5
    assert last["vGw"] + last["wGv"] < 2 * last["ee"]
    # G is not symmetric, yet its symmetric part is positive definite: ‖·‖_G is a norm
    assert example["G_sym_min_eigenvalue"] > 0
    assert any(example["G_asym"][i][j] != 0 for i in range(N) for j in range(N))


def test_counterexample_is_the_one_the_module_docstring_names(example):
    assert example["data"] == {"H": [[1]], "J": [[2]], "c": [1], "rdot": [1], "lb": [0], "ub": [1]}
    assert example["U_star"] == [Fraction(1, 2), Fraction(3, 4)]
    assert example["failing_iteration"] == 5


def test_counterexample_markdown_has_the_table(example):
    md = fidelity.counterexample_markdown(example)
    assert "**fails**" in md
    assert md.count("| holds |") == example["failing_iteration"]
    assert "(30)" in md


# --- M3's readings ---------------------------------------------------------------------------


def _dense_reading(name, form, e):
    """(Q e, ρ) of each reading of eq. (24) with dense matrices."""
    M = form.M
    eye = np.eye(M.shape[0])
    A = eye + np.linalg.inv(M)
    v = A @ e
    ee = float(e @ e)
    den = {
        "M3-literal": v @ A @ v,
        "M3-E47den": e @ A @ e,
        "M3-Mnorm": v @ M @ v,
        "M3-2norm": v @ v,
    }[name]
    return v, ee / float(den)


def _identity_variants(problems):
    for qp in problems:
        yield qp, False
        yield make_qp(np.eye(qp.n), qp.c, qp.J, qp.rdot, qp.lb, qp.ub), True


@pytest.mark.parametrize("name", list(fidelity.M3_READINGS))
def test_reading_rules_match_their_dense_formulas(name):
    rule = fidelity.M3_READINGS[name]
    for qp, h_identity in _identity_variants(random_qps(20, seed=13)):
        n, m = qp.n, qp.m
        f = plpe_form(qp)
        F, V = workspace(n, m)
        factorize(qp.H, qp.J, n, m, F, V[0], 1e-14, h_identity)
        U = np.random.default_rng(n + 7 * m).normal(size=n + m)
        e, w = np.zeros(n + m), np.zeros(n + m)
        ee = residual(qp.H, qp.J, qp.c, qp.rdot, qp.lb, qp.ub, 1e10, U, w, e, h_identity)
        d = np.zeros(n + m)
        rho = rule(qp.H, qp.J, n, m, F, e, ee, d, w, np.zeros(n + m), h_identity)
        d_ref, rho_ref = _dense_reading(name, f, f.error(U))
        assert rho == pytest.approx(rho_ref, rel=1e-8)
        assert np.allclose(d, d_ref, rtol=1e-7, atol=1e-9)


def test_readings_are_not_registered_solvers():
    names = set(available_solvers())
    assert not names & set(fidelity.M3_READINGS)


def test_each_reading_solves_an_rmp_step_to_the_reference():
    # M3 has no convergence proof (Remark 2); on this RMP step (H = I) every reading converges
    qp = rmp_qps(10)[7]
    ref = reference_qp(qp)
    for name in fidelity.M3_READINGS:
        solver = fidelity.reading_solver(name)
        settings = {"tol": 1e-9, "max_iter": 200000, "omega": 1e10, "rcond": 1e-12}
        sol = solver.solve(qp, settings)
        assert sol.solved, (name, sol.message)
        assert np.allclose(sol.x, ref.x, atol=1e-6), name


def test_the_literal_reading_tracks_like_the_registered_M3():
    sc = load_scenario("four_petals", tau=0.01)
    mine = track(sc, fidelity.reading_solver("M3-literal"), preset="paper", max_steps=30)
    theirs = track(sc, "M3", preset="paper", max_steps=30)
    assert mine.tier == theirs.tier == "compiled"
    assert np.array_equal(mine.iterations, theirs.iterations)
    assert np.array_equal(mine.theta, theirs.theta)


def _synthetic(m3_ratio):
    """A table shaped like m3_readings' with given M3/E47 time ratios per reading."""
    rows = []
    paper = fidelity.paper_times()
    for name in fidelity.PAPER_PATHS:
        for preset in fidelity.PRESETS:
            for method in fidelity.OTHERS:
                rows.append((name, preset, method, "method", paper[name][method]))
            for reading, ratio in m3_ratio.items():
                rows.append((name, preset, reading, "reading", ratio * paper[name]["E47"]))
    df = pd.DataFrame(rows, columns=["scenario", "preset", "method", "kind", "time_s"])
    df["tau_ms"] = 1.0
    df["denominator"] = df.method.map(fidelity.M3_DENOMINATORS).fillna("")
    for col in ("total_iterations", "iterations_mean", "failed_steps", "drift_norm", "runs"):
        df[col] = 0
    df["max_position_error"] = 0.0
    df["time_vs_E47"] = 1.0
    return df


def test_conclusion_is_computed_from_the_data():
    df = _synthetic({"M3-literal": 1.2, "M3-E47den": 9.0, "M3-Mnorm": 0.5, "M3-2norm": 30.0})
    rank = fidelity.m3_ranking(df)
    e47den = rank[rank.reading == "M3-E47den"]
    assert (e47den.M3_rank == 6).all() and e47den.same_order.all()
    concl = fidelity.m3_conclusion(df)
    assert concl["paper"]["reproduces"] == ["M3-E47den"]
    assert concl["paper"]["rank_as_paper"] == ["M3-E47den", "M3-2norm"]
    assert concl["high"]["closest"] == "M3-E47den"
    md = fidelity.m3_markdown(df)
    assert "M3-E47den reproduce(s) the paper" in md
    none = fidelity.m3_conclusion(_synthetic({"M3-literal": 1.2, "M3-2norm": 25.0}))
    assert none["paper"]["reproduces"] == []
    assert none["paper"]["closest"] == "M3-2norm"
