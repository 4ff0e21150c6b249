"""Every solver against the verified reference; validation; failures as statuses."""

from __future__ import annotations

import numpy as np
import pytest

import rmpbench
from rmpbench.plpe.methods import METHODS
from rmpbench.reference import ReferenceFailure, compare
from rmpbench.registry import solve_qp
from rmpbench.scenario import load_scenario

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


#: What each solver measurably solves at preset high (of rmp_qps(60), random_qps(200)),
#: with max_iter 20000 for the six methods: measured with rmpbench 0.1 on the reference
#: machine. Every answer labelled solved must also be within 1e-6 of the verified optimum.
#: The iterative methods that hit the iteration cap on some problems get a margin of 2.
FLOORS = {
    "94LVI": (55 - 2, 13 - 2),
    "E47": (60, 200),
    "M3": (2, 84 - 2),
    "M4": (55 - 2, 200),
    "M5": (46 - 2, 194 - 2),
    "M6": (60, 174 - 2),
    "osqp-compiled": (60, 199),
    "osqp": (60, 199),
    "osqp-native": (60, 199),
    "proxqp": (59, 199),
    "proxqp-native": (58, 199),
}
#: every other solver: all of both families
FULL = (60, 200)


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
    if rmpbench.get_solver(solver).family == "structured" and family == "random_problems":
        # a dense H: refused as not applicable, never solved (tests/test_structured.py
        # solves these problems with H made diagonal)
        assert solved == 0
        assert solve_qp(solver, problems[0], preset="high").status == rmpbench.Status.NOT_APPLICABLE
        return
    floor = FLOORS.get(solver, FULL)[0 if family == "rmp_problems" else 1]
    assert solved >= floor, f"{solver} solved {solved}/{len(problems)}, floor {floor}"


def test_dual_has_the_paper_sign(rmp_problems):
    qp, ref = rmp_problems[0][3], rmp_problems[1][3]
    for solver in ("E47", "daqp", "osqp", "cvxpy-clarabel"):
        sol = solve_qp(solver, qp, preset="high")
        assert np.allclose(sol.dual, ref.dual, atol=1e-5), solver


@pytest.mark.parametrize("solver", ["E47", "M6"])
def test_a_neighbouring_optimum_as_warm_start_saves_iterations(solver):
    """Consecutive QPs of the four-petal stream: the previous QP's verified optimum as the
    warm start needs fewer iterations in total than cold starts (not on every QP: E47 takes
    9 from a neighbour's optimum where it takes 5 from zero on one of them). OSQP stops on
    this stream after 50 iterations from either start (it checks for termination every 25);
    its warm starts are tested in tests/test_osqp_compiled.py on the random family."""
    from rmpbench.stream import subproblems

    stream = subproblems(load_scenario("four_petals", tau=0.01), stride=25)
    saved = 0
    for k in range(1, len(stream), 5):
        qp = stream.qp(k)
        neighbour = np.concatenate([stream.x_ref[k - 1], stream.dual_ref[k - 1]])
        cold = solve_qp(solver, qp, preset="high")
        warm = solve_qp(solver, qp, preset="high", warm_start=neighbour)
        assert cold.solved and warm.solved
        assert np.max(np.abs(warm.x - stream.x_ref[k])) <= 1e-6
        saved += cold.iterations - warm.iterations
    assert saved > 0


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


#: The six methods tell infeasibility only when the dual reaches the ω box (eq. (18)); on
#: this problem (ω = 1e10) the iteration runs out first. Every other solver tells it, or
#: rmpbench's LP check does when a backend only says it found no solution.
CANNOT_TELL = set(METHODS)


@pytest.mark.parametrize("solver", rmpbench.available_solvers())
def test_infeasible_problem_is_never_solved_and_is_infeasible_where_told(solver):
    # x1 + x2 = 5 with |x| ≤ 1 has no point; the LP (HiGHS through scipy) proves it
    args = (np.eye(2), np.zeros(2), np.ones((1, 2)), [5.0], -np.ones(2), np.ones(2))
    with pytest.raises(ReferenceFailure) as info:
        rmpbench.reference(*args)
    assert info.value.infeasible
    sol = rmpbench.solve(
        solver, *args, preset="paper", **({"max_iter": 2000} if solver in METHODS else {})
    )
    assert sol.status != rmpbench.Status.SOLVED
    if solver in CANNOT_TELL:
        assert sol.status == rmpbench.Status.MAX_ITER
    else:
        assert sol.status == rmpbench.Status.INFEASIBLE, (solver, sol.status, sol.message)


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


def test_reference_is_optimal_by_an_independent_argument(random_problems):
    """A feasible point whose objective is no higher than a second solver's optimum is
    optimal (the QP is convex with a unique minimiser): checked against DAQP through its own
    Python API, with multipliers nowhere involved; and the KKT conditions with multipliers
    fitted here from x alone (least squares on the free variables), complementarity
    included."""
    import daqp

    for qp, ref in zip(*random_problems, strict=True):
        assert qp.equality_residual(ref.x) <= 1e-9 and qp.bound_violation(ref.x) <= 1e-12
        n, m = qp.n, qp.m
        sense = np.r_[np.zeros(n), np.full(m, 5)].astype(np.int32)
        x, *_ = daqp.solve(qp.H, qp.c, qp.J, np.r_[qp.ub, qp.rdot], np.r_[qp.lb, qp.rdot], sense)
        assert qp.objective(ref.x) <= qp.objective(np.asarray(x)) + 1e-9
        g = qp.H @ ref.x + qp.c
        free = (ref.x - qp.lb > 1e-9) & (qp.ub - ref.x > 1e-9)
        dual = np.linalg.lstsq(qp.J[:, free].T, g[free], rcond=None)[0]
        z = g - qp.J.T @ dual  # = z⁻ − z⁺ (eq. (15))
        assert np.max(np.abs(z[free]), initial=0.0) <= 1e-8
        at_lower, at_upper = ~free & (ref.x - qp.lb <= 1e-9), ~free & (qp.ub - ref.x <= 1e-9)
        assert np.all(z[at_lower & ~at_upper] >= -1e-8)  # dual feasibility at a lower bound
        assert np.all(z[at_upper & ~at_lower] <= 1e-8)  # … and at an upper bound
    active = sum(ref.n_active > 0 for ref in random_problems[1])
    assert active >= 0.5 * len(random_problems[1])


def test_reference_agrees_with_a_second_solver(random_problems):
    for qp, ref in list(zip(*random_problems, strict=True))[:50]:
        sol = solve_qp("clarabel", qp, preset="high")
        assert np.max(np.abs(sol.x - ref.x)) <= 1e-6
