"""Every solver against the verified reference; validation; failures as statuses."""

from __future__ import annotations

import numpy as np
import pytest

import rmpbench
from rmpbench.plpe.methods import METHODS
from rmpbench.reference import ReferenceFailure, compare
from rmpbench.registry import solve_qp

BACKENDS = [s for s in rmpbench.available_solvers() if s not in METHODS]
#: a shorter max_iter keeps the test quick; a method that needs more reports "max_iter",
#: which this test accepts: it checks that no answer labelled "solved" is wrong.
FAST = {"max_iter": 20000}


def test_registry_lists_six_methods_and_five_backends():
    names = rmpbench.available_solvers()
    assert names[:6] == list(METHODS)
    assert len(BACKENDS) >= 5
    assert {"osqp", "clarabel", "proxqp", "daqp"} <= set(names)


def test_unknown_solver_lists_valid_names():
    with pytest.raises(ValueError, match="valid solvers: 94LVI, E47"):
        rmpbench.solve(
            "nope", np.eye(2), np.zeros(2), np.ones((1, 2)), [1.0], -np.ones(2), np.ones(2)
        )


@pytest.mark.parametrize("family", ["rmp_problems", "random_problems"])
@pytest.mark.parametrize("solver", rmpbench.available_solvers())
def test_every_solved_answer_matches_the_reference_at_high(solver, family, request):
    problems, refs = request.getfixturevalue(family)
    settings = FAST if solver in METHODS else {}
    solved = 0
    for qp, ref in zip(problems, refs, strict=True):
        sol = solve_qp(solver, qp, preset="high", **settings)
        assert isinstance(sol.status, rmpbench.Status)
        if sol.solved:
            solved += 1
            cmp = compare(sol, ref, tol=1e-6)
            assert cmp.passed, f"{solver}: solved but ‖x − x*‖∞ = {cmp.x_error:.3g}"
    if family == "rmp_problems" and solver in ("E47", "M6"):
        assert solved == len(problems), f"{solver} solved {solved}/{len(problems)}"
    if family == "rmp_problems" and solver in BACKENDS:
        # ProxQP finds no solution for one of the 60 through qpsolvers (three bounds active,
        # at eps_abs 1e-8 and 1e-9 alike) and for two with its native dense workspace;
        # every other backend solves all of them.
        allowed = 2 if solver.startswith("proxqp") else 0
        assert solved >= len(problems) - allowed, f"{solver} solved {solved}/{len(problems)}"


def test_dual_has_the_paper_sign(rmp_problems):
    qp, ref = rmp_problems[0][3], rmp_problems[1][3]
    for solver in ("E47", "daqp", "osqp", "cvxpy-clarabel"):
        sol = solve_qp(solver, qp, preset="high")
        assert np.allclose(sol.dual, ref.dual, atol=1e-5), solver


def test_warm_start_from_solution_reduces_iterations(rmp_problems):
    qp = rmp_problems[0][0]
    cold = solve_qp("E47", qp, preset="high")
    warm = solve_qp("E47", qp, preset="high", warm_start=cold)
    assert warm.iterations == 0 and warm.solved
    assert np.allclose(warm.x, cold.x)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"H": np.eye(3)}, "H: shape"),
        ({"H": np.array([[1.0, 2.0], [0.0, 1.0]])}, "H: not symmetric"),
        ({"H": -np.eye(2)}, "H: not positive definite"),
        ({"c": [np.nan, 0.0]}, "c: contains NaN"),
        ({"J": np.ones((1, 3))}, "J: has 3 columns"),
        ({"J": np.ones((3, 2)), "rdot": np.ones(3)}, "J: has m = 3 rows"),
        ({"rdot": [1.0, 2.0]}, "rdot: length 2"),
        ({"lb": [0.0, 2.0]}, r"lb, ub: lb\[1\]"),
        ({"ub": [1.0]}, "ub: length 1"),
        ({"c": "abc"}, "c: cannot be read"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    args = {
        "H": np.eye(2),
        "c": np.zeros(2),
        "J": np.ones((1, 2)),
        "rdot": [1.0],
        "lb": -np.ones(2),
        "ub": np.ones(2),
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        rmpbench.solve("E47", **args)


@pytest.mark.parametrize("solver", rmpbench.available_solvers())
def test_infeasible_problem_is_never_solved(solver):
    # x1 + x2 = 5 with |x| ≤ 1 has no point
    args = (np.eye(2), np.zeros(2), np.ones((1, 2)), [5.0], -np.ones(2), np.ones(2))
    sol = rmpbench.solve(
        solver, *args, preset="paper", **({"max_iter": 2000} if solver in METHODS else {})
    )
    assert sol.status != rmpbench.Status.SOLVED
    with pytest.raises(ReferenceFailure) as info:
        rmpbench.reference(*args)
    assert info.value.infeasible


@pytest.mark.parametrize("method", ["E47", "M3", "M6"])
def test_rank_deficient_J_gives_singular(method):
    J = np.array([[1.0, 0.0, 1.0], [2.0, 0.0, 2.0]])
    sol = rmpbench.solve(method, np.eye(3), np.zeros(3), J, [1.0, 2.0], -np.ones(3), np.ones(3))
    assert sol.status == rmpbench.Status.SINGULAR
    assert sol.x is None


def test_raising_backend_gives_failed_status():
    class Broken:
        name = "broken"
        family = "qpsolvers"

        def solve(self, qp, settings, warm_start=None):
            raise RuntimeError("boom")

    rmpbench.register(Broken())
    try:
        sol = rmpbench.solve(
            "broken", np.eye(2), np.zeros(2), np.ones((1, 2)), [1.0], -np.ones(2), np.ones(2)
        )
        assert sol.status == rmpbench.Status.FAILED and "boom" in sol.message
    finally:
        rmpbench.registry.unregister("broken")


def test_reference_kkt_is_verified_independently(random_problems):
    for qp, ref in zip(*random_problems, strict=True):
        # stationarity with the reported multipliers, recomputed here
        r = qp.H @ ref.x + qp.c - qp.J.T @ ref.dual - ref.z_lower + ref.z_upper
        assert np.max(np.abs(r)) <= 1e-9
        assert qp.equality_residual(ref.x) <= 1e-9
        assert qp.bound_violation(ref.x) <= 1e-12
        assert ref.z_lower.min() >= -1e-12 and ref.z_upper.min() >= -1e-12
    active = sum(ref.n_active > 0 for ref in random_problems[1])
    assert active >= 0.5 * len(random_problems[1])


def test_reference_agrees_with_a_second_solver(random_problems):
    for qp, ref in list(zip(*random_problems, strict=True))[:50]:
        sol = solve_qp("clarabel", qp, preset="high")
        assert np.max(np.abs(sol.x - ref.x)) <= 1e-6
