"""dual-newton (rmpbench/structured): the exact structured method against the verified
reference (cold and warm), the KKT conditions on random diagonal QPs, degenerate and
rank-deficient equality rows, the Farkas certificate of an infeasible QP (checked by an LP),
a dense H refused, and its closed loop against daqp-compiled's."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from rmpbench.checks import kkt_residuals
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.registry import get_solver, solve_qp
from rmpbench.scenario import load_scenario
from rmpbench.status import Status
from rmpbench.stream import solve_along, subproblems
from rmpbench.tracking import track
from rmpbench.words import Family

NAME = "dual-newton"
X_TOL = 1e-9  # ‖x − x*‖∞ [rad/s]


def _x_error(sol, ref) -> float:
    return float(np.max(np.abs(sol.x - ref.x)))


def test_it_is_labelled_structured_and_compiled():
    entry = get_solver(NAME)
    assert entry.family == Family.STRUCTURED
    assert "diagonal" in entry.description


@pytest.mark.parametrize("family", ["rmp_problems", "random_diagonal_problems"])
def test_cold_answers_match_the_verified_reference(family, request):
    problems, refs = request.getfixturevalue(family)
    for k, (qp, ref) in enumerate(zip(problems, refs, strict=True)):
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED, (k, sol.message)
        assert _x_error(sol, ref) <= X_TOL, (k, _x_error(sol, ref))
        # the multipliers of Jx = rdot are the reference's (eq. (14)-(16))
        scale = max(1.0, float(np.max(np.abs(ref.dual[: qp.m]))))
        assert np.max(np.abs(sol.dual[: qp.m] - ref.dual[: qp.m])) <= 1e-7 * scale, k


def test_warm_starts_along_a_stream_match_and_save_steps():
    stream = subproblems(load_scenario("four_petals_joint5_limit", tau=0.01), stride=2)
    assert stream.active.any(axis=1).mean() > 0.2  # bound changes along the stream
    warm = solve_along(stream, NAME, "high", warm=True)
    cold = solve_along(stream, NAME, "high", warm=False)
    for along in (warm, cold):
        assert (along.status == Status.SOLVED).all()
        assert float(np.max(along.x_error)) <= X_TOL
    assert warm.iterations.mean() < cold.iterations.mean()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 9),
    m=st.integers(1, 3),
)
def test_random_diagonal_qps_satisfy_the_kkt_conditions(seed, n, m):
    rng = np.random.default_rng(seed)
    if m >= n:
        m = n - 1
    h = rng.uniform(0.1, 10.0, n)
    J = rng.normal(size=(m, n))
    lb, ub = -rng.uniform(0.1, 2.0, n), rng.uniform(0.1, 2.0, n)
    x_feasible = rng.uniform(lb, ub)  # rdot reachable inside the box
    qp = make_qp(np.diag(h), rng.normal(size=n) * 3.0, J, J @ x_feasible, lb, ub)
    sol = solve_qp(NAME, qp, preset="high")
    assert sol.status == Status.SOLVED, sol.message
    res = kkt_residuals(qp, sol.x, sol.dual)
    assert max(res.values()) <= 1e-12, res
    ref = reference_qp(qp)
    assert _x_error(sol, ref) <= 1e-8


def test_repeated_and_dependent_rows_are_solved():
    # row 3 = row 1 + row 2 (rank 2 of 3), a consistent rdot: the optimum is unique in x
    J = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    x0 = np.array([0.2, -0.1, 0.3, 0.05])
    qp = make_qp(np.eye(4), np.array([1.0, -2.0, 0.5, 0.0]), J, J @ x0, -np.ones(4), np.ones(4))
    sol = solve_qp(NAME, qp, preset="high")
    assert sol.status == Status.SOLVED, sol.message
    ref = reference_qp(make_qp(qp.H, qp.c, J[:2], (J @ x0)[:2], qp.lb, qp.ub))
    assert _x_error(sol, ref) <= X_TOL
    # a degenerate optimum: every variable at a bound, the rows met at the corner
    corner = np.array([1.0, -1.0, 1.0, -1.0])
    qp = make_qp(np.eye(4), -5.0 * corner, J[:2], J[:2] @ corner, -np.ones(4), np.ones(4))
    sol = solve_qp(NAME, qp, preset="high")
    assert sol.status == Status.SOLVED, sol.message
    assert np.max(np.abs(sol.x - corner)) <= X_TOL


def test_a_warm_start_onto_a_zero_optimum_is_solved_in_one_step():
    """A path's corner: rdot = 0 and c = 0, so x* = 0 and ς* = 0 (x = 0 is feasible and
    ½xᵀHx > 0 elsewhere); from the previous step's multipliers the Newton step lands on
    y of the size of its rounding, where F is no difference of larger terms (its relative
    residual by F's own sizes stays near 1 at every further step: the closed loop of
    five_star_no_drift_criterion ended "inaccurate" at each of the star's corners)."""
    J = np.array([[0.6, -0.3, 0.2, 0.05, 0.1, 0.0], [0.1, 0.5, -0.4, 0.02, 0.0, 0.0]])
    J = np.vstack([J, [0.3, 0.2, 0.1, -0.6, 0.05, 1e-17]])
    before = make_qp(np.eye(6), np.zeros(6), J, np.array([1e-4, -3e-4, 4e-5]), *_box(6))
    warm = solve_qp(NAME, before, preset="high")
    assert warm.status == Status.SOLVED and np.abs(warm.dual).max() > 1e-5
    corner = make_qp(np.eye(6), np.zeros(6), J, np.zeros(3), *_box(6))
    sol = solve_qp(NAME, corner, preset="high", warm_start=warm)
    assert sol.status == Status.SOLVED, sol.message
    assert sol.iterations == 1
    assert np.max(np.abs(sol.x)) <= 1e-15 * np.max(np.abs(warm.x))
    track_ = track("five_star_no_drift_criterion", NAME, preset="high", max_steps=3001)
    assert track_.n_failed_steps == 0, track_.message


def _box(n: int) -> tuple[np.ndarray, np.ndarray]:
    return -1.5 * np.ones(n), 1.5 * np.ones(n)


def test_an_infeasible_qp_gets_a_farkas_certificate_that_an_lp_confirms():
    # x₁ + x₂ = 5 and x₂ − x₃ = 0 with |x| ≤ 1
    J = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, -1.0]])
    rdot = np.array([5.0, 0.0])
    qp = make_qp(np.eye(3), np.zeros(3), J, rdot, -np.ones(3), np.ones(3))
    lp = linprog(np.zeros(3), A_eq=J, b_eq=rdot, bounds=list(zip(qp.lb, qp.ub, strict=True)))
    assert lp.status == 2  # the LP says infeasible too
    sol = solve_qp(NAME, qp, preset="high")
    assert sol.status == Status.INFEASIBLE, sol.message
    d = sol.extras["certificate"]
    # dᵀrdot exceeds the largest dᵀJx over the box: no x in the box meets Jx = rdot
    g = J.T @ d
    box_max = float(np.sum(np.where(g > 0, g * qp.ub, g * qp.lb)))
    assert float(d @ rdot) > box_max + 1e-9
    assert sol.extras["certificate_margin"] > 0.0


def test_a_dense_h_is_refused_not_solved(random_problems):
    dense = random_problems[0][0]
    assert np.count_nonzero(dense.H - np.diag(np.diag(dense.H))) > 0
    sol = solve_qp(NAME, dense, preset="high")
    assert sol.status == Status.NOT_APPLICABLE
    assert "diagonal" in sol.message and sol.x is None


def test_the_closed_loop_equals_daqp_compiled():
    for scenario, steps in (("four_petals", 4000), ("four_petals_joint5_limit", 1500)):
        ours = track(scenario, NAME, preset="high", max_steps=steps)
        daqp = track(scenario, "daqp-compiled", preset="high", max_steps=steps)
        assert ours.tier == daqp.tier == "compiled"
        assert not ours.failed and not daqp.failed, (ours.message, daqp.message)
        assert np.max(np.abs(ours.theta - daqp.theta)) <= 1e-9, scenario


def test_the_studys_counts_agree_with_the_per_qp_iterations():
    from rmpbench.bench.structured import HISTOGRAM_MAX, newton_counts

    stream = subproblems(load_scenario("five_star_joint5_limit", tau=0.01), stride=3)
    counts = newton_counts(stream)
    along = solve_along(stream, NAME, "high", warm=True)
    assert counts["QPs"] == len(along.iterations)
    assert counts["Newton steps"] == int(along.iterations.sum())
    hist = [counts[f"QPs with {k} steps"] for k in range(HISTOGRAM_MAX)]
    hist.append(counts[f"QPs with ≥ {HISTOGRAM_MAX} steps"])
    assert hist == [int(np.sum(along.iterations == k)) for k in range(HISTOGRAM_MAX)] + [
        int(np.sum(along.iterations >= HISTOGRAM_MAX))
    ]
    assert 0 <= counts["line searches"] <= counts["Newton steps"]
