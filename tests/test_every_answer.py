"""Every answer measured (issue 26, item 3): an answer the checks relabel keeps its measured
distance to x*, an answer without x is a failure counted apart, and the worst and p99 are
over every answer with an x."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
import qpsolvers

import rmpbench
from rmpbench.cases import Case, CaseSettings, Kind, run_case, steps_file, stream_file
from rmpbench.problem import Solution
from rmpbench.registry import solve_qp, unregister
from rmpbench.status import Status
from rmpbench.stream import _given, solve_along, subproblems
from rmpbench.tables import xval_table

#: The first QPs of the joint-limit stream: 94LVI and E47 at tol = 0.01 leave most of them
#: failed or inaccurate by rmpbench's checks (success 0.07 % in the reference report).
QPS = 200


@pytest.fixture(scope="module")
def stream():
    return subproblems("five_star_joint5_limit", max_steps=QPS)


def _second_solver_optimum(qp) -> np.ndarray:
    """x* of ``qp`` by quadprog through qpsolvers (a dual active-set method: exact up to
    rounding), independent of rmpbench's reference."""
    problem = qpsolvers.Problem(qp.H, qp.c, None, None, qp.J, qp.rdot, qp.lb, qp.ub)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = qpsolvers.solve_problem(problem, solver="quadprog")
    assert sol.found
    return np.asarray(sol.x)


def test_a_relabelled_answer_keeps_its_measured_distance(stream):
    along = solve_along(stream, "E47", "high", warm=False, tol=0.01)
    relabelled = np.flatnonzero(along.status != Status.SOLVED)
    assert relabelled.size > QPS // 2  # the loose tolerance fails most of rmpbench's checks
    for k in relabelled:
        qp = stream.qp(int(k))
        # the same cold solve through the Python API: the solver's own answer
        sol = solve_qp("E47", qp, preset="high", tol=0.01)
        assert sol.status == along.status[k] and sol.x is not None
        assert np.allclose(along.x[k], sol.x, rtol=0.0, atol=1e-14)
        expected = float(np.max(np.abs(sol.x - _second_solver_optimum(qp))))
        assert expected > 1e-6  # a real miss, not rounding
        assert along.x_error[k] == pytest.approx(expected, rel=1e-6, abs=1e-10)
        bound = max(float(np.max(qp.lb - sol.x)), float(np.max(sol.x - qp.ub)), 0.0)
        eq = float(np.max(np.abs(qp.J @ sol.x - qp.rdot)))
        assert along.violation[k] == pytest.approx(max(bound, eq), rel=1e-9, abs=1e-15)
        assert not along.passed[k]


def test_94lvi_at_a_loose_tol_shows_its_true_worst_error(stream):
    along = solve_along(stream, "94LVI", "high", warm=True, tol=0.01)
    s = along.summary()
    errors = np.max(np.abs(along.x - stream.x_ref), axis=1)
    assert np.all(np.isfinite(errors)) and s["answers_missing"] == 0
    assert s["success_rate"] < 0.1
    assert s["x_error_worst"] >= s["x_error_p99"] > 0.0
    assert s["x_error_worst"] == pytest.approx(float(np.max(errors)), rel=1e-12)
    assert s["x_error_p99"] == pytest.approx(float(np.quantile(errors, 0.99)), rel=0.05)
    # at tol = 0.01 on ‖e(U)‖₂ the answers are ~1e-2 off, far past success_tol 1e-6
    assert s["x_error_worst"] > 1e-3


class _Planted:
    """A Python solver answering the stream's verified optima, except: no x on MISSING,
    a NaN x labelled solved on NAN, x* + OFFSET in x₁ labelled max_iter on OFF, and
    x* + WRONG in x₂ labelled solved on BAD (infeasible: the checks relabel it failed)."""

    name = "planted"
    family = "plugin"
    MISSING, NAN, OFF, OFFSET, BAD, WRONG = (3, 10), (5,), (7,), 2e-3, (12,), 5e-3

    def __init__(self, stream):
        self.index = {self._key(stream.qp(k)): k for k in range(len(stream))}
        assert len(self.index) == len(stream)
        self.x_ref = stream.x_ref

    @staticmethod
    def _key(qp) -> bytes:
        return qp.c.tobytes() + qp.J.tobytes() + qp.rdot.tobytes()

    def solve(self, qp, settings, warm_start=None):
        k = self.index[self._key(qp)]
        x = self.x_ref[k].copy()
        if k in self.MISSING:
            return Solution(self.name, Status.FAILED, message="planted: no answer")
        if k in self.NAN:
            x[0] = np.nan
        status = Status.SOLVED
        if k in self.OFF:
            x[1] += self.OFFSET
            status = Status.MAX_ITER
        if k in self.BAD:
            x[2] += self.WRONG
        return Solution(self.name, status, x=x)


def test_an_answer_without_x_is_a_failure_counted_apart(tmp_path):
    short = subproblems("five_star_joint5_limit", max_steps=30)
    rmpbench.register(_Planted(short))
    try:
        along = solve_along(short, "planted", "high")
        case = Case(Kind.XVAL, "five_star_joint5_limit", "planted")
        arrays = {"scenario": np.array(short.scenario), **short.fields()}
        out = run_case(CaseSettings(), case, None, {"files": {stream_file(case): arrays}})
    finally:
        unregister("planted")
    s = along.summary()
    assert s["answers_missing"] == 3  # two without x, one whose NaN x was dropped
    assert along.status[12] == Status.FAILED  # relabelled: it violates Jx = rdot
    assert s["success_rate"] == pytest.approx(25 / 30)  # the three, max_iter and failed
    # worst and p99 over the 27 answers with an x: the relabelled one is the worst
    assert s["x_error_worst"] == pytest.approx(_Planted.WRONG, rel=1e-12)
    assert s["x_error_p99"] == pytest.approx(_Planted.WRONG, rel=1e-12)
    assert s["x_error_median"] == 0.0
    assert along.x_error[7] == pytest.approx(_Planted.OFFSET) and not along.passed[7]
    assert np.all(np.isinf(along.x_error[[3, 5, 10]])) and not along.passed[[3, 5, 10]].any()
    qp = short.qp(12)
    expected = float(np.max(np.abs(qp.J[:, 2]))) * _Planted.WRONG  # J x* = rdot
    assert s["violation_worst"] == pytest.approx(expected, rel=1e-6)
    # the case row, the cross-validation table and its CSV carry the count
    row = out["row"]
    assert row["answers_missing"] == 3 and row["x_error_worst"] == s["x_error_worst"]
    table = xval_table(pd.DataFrame([row]))
    table.to_csv(tmp_path / "xval.csv", index=False)
    back = pd.read_csv(tmp_path / "xval.csv")
    assert back["answers_missing"].tolist() == [3]
    assert back["x_error_p99"].iloc[0] == pytest.approx(_Planted.WRONG)
    steps = out["files"][steps_file(case)]
    assert steps["x_error"][7] == pytest.approx(_Planted.OFFSET)
    assert steps["x_error"][12] == pytest.approx(_Planted.WRONG) and not steps["passed"][12]


def test_a_compiled_pass_has_no_x_where_the_kernel_left_its_start_point():
    """_given: a kernel with no answer leaves U as it was (the previous answer when warm
    and that one was solved, else zero)."""
    x = np.array([[1.0, 2.0], [1.0, 2.0], [0.5, 0.5], [0.0, 0.0], [0.5, 0.5], [np.nan, 1.0]])
    status = np.array(
        [Status.SOLVED, Status.MAX_ITER, Status.INACCURATE, Status.MAX_ITER, Status.FAILED,
         Status.SOLVED]
    )  # fmt: skip
    # QP 1 left QP 0's answer (no x); QP 2 moved (an x); QP 3 started from zero after an
    # unsolved QP and left it (no x); QP 4 is failed (no answer); QP 5 is not finite
    assert _given(x, status, warm=True).tolist() == [True, False, True, False, False, False]
    # cold, every QP starts from zero: QP 1 moved from it
    assert _given(x, status, warm=False).tolist() == [True, True, True, False, False, False]


def test_compare_measures_any_status_and_takes_a_non_finite_x_for_none(stream):
    from rmpbench.reference import compare_to_optimum

    qp, x_star = stream.qp(0), stream.x_ref[0]
    x = x_star.copy()
    x[1] += 3e-4
    off = compare_to_optimum(Solution("s", Status.INACCURATE, x=x), qp, x_star)
    assert off.x_error == pytest.approx(3e-4) and not off.passed
    nan = compare_to_optimum(Solution("s", Status.SOLVED, x=np.full(qp.n, np.nan)), qp, x_star)
    assert nan.x_error == np.inf and not nan.passed
