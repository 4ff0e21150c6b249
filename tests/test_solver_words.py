"""The solver's own words and clock: a failure keeps the solver's status and explanation,
and the solver-internal time is the solver's own timer where it keeps one ("solver"), else
labelled "wrapper" (rmpbench.words.Clock)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import qpsolvers

from rmpbench.backends import qpsolvers_backend
from rmpbench.problem import make_qp
from rmpbench.registry import solve_qp
from rmpbench.stream import subproblems
from rmpbench.tables import timing_table
from rmpbench.tracking import track
from rmpbench.words import Clock, Tier

#: x1 + x2 = 5 with both in [-1, 1]: no feasible point
INFEASIBLE = make_qp(
    np.eye(2), np.zeros(2), np.array([[1.0, 1.0]]), np.array([5.0]), -np.ones(2), np.ones(2)
)


@pytest.mark.parametrize(
    ("solver", "word"),
    [
        ("clarabel", "clarabel status PrimalInfeasible"),
        ("osqp", "osqp status primal infeasible"),
        ("piqp", "piqp status PIQP_PRIMAL_INFEASIBLE"),
        ("proxqp", "proxqp status PROXQP_PRIMAL_INFEASIBLE"),
        ("highs", "highs model status 'Infeasible'"),
    ],
)
def test_an_infeasible_qp_keeps_the_solvers_status_word(solver, word):
    sol = solve_qp(solver, INFEASIBLE, preset="paper")
    assert sol.status.label == "infeasible"
    assert word in sol.message


def test_highs_solve_error_carries_its_model_status_and_log_line():
    """Step 14 of five_star_joint5_limit: HiGHS's QP solver stops with dual infeasibilities
    it reports itself (model status "Solve error"); rmpbench said "backend found no
    solution"."""
    qp = subproblems("five_star_joint5_limit", max_steps=15).qp(14)
    sol = solve_qp("highs", qp, preset="high")
    assert sol.status.label == "failed"
    assert "highs model status 'Solve error'" in sol.message
    assert "QP solver claims optimality, but with" in sol.message
    assert "dual(" in sol.message  # HiGHS's own count of the dual infeasibilities


class _Capture:
    """qpsolvers.solve_problem wrapped: each call's qpsolvers Solution kept."""

    def __init__(self) -> None:
        self.solutions: list = []
        self._real = qpsolvers.solve_problem

    def __call__(self, *args, **kwargs):
        sol = self._real(*args, **kwargs)
        self.solutions.append(sol)
        return sol


def _captured_loop(monkeypatch, solver: str):
    capture = _Capture()
    monkeypatch.setattr(qpsolvers_backend.qpsolvers, "solve_problem", capture)
    tr = track("four_petals", solver, preset="high", tier="python-api", max_steps=20)
    assert len(capture.solutions) == tr.steps
    return tr, capture.solutions


def test_clarabel_internal_time_is_its_own_solve_time(monkeypatch):
    tr, solutions = _captured_loop(monkeypatch, "clarabel")
    own = np.array([s.extras["solve_time"] for s in solutions])
    wrapper = np.array([s.solve_time for s in solutions])
    np.testing.assert_array_equal(tr.internal_time, own)
    assert not np.array_equal(own, wrapper)  # the two clocks differ: the test can tell them
    assert tr.extras["clock"] == Clock.SOLVER


@pytest.mark.parametrize(("solver", "unit"), [("osqp", 1.0), ("piqp", 1.0), ("proxqp", 1e-6)])
def test_osqp_piqp_proxqp_internal_time_is_their_own_run_time(monkeypatch, solver, unit):
    tr, solutions = _captured_loop(monkeypatch, solver)
    own = np.array([s.extras["info"].run_time * unit for s in solutions])
    assert np.all(own > 0.0), "the preset must switch the solver's timings on"
    np.testing.assert_allclose(tr.internal_time, own, rtol=1e-12)
    assert tr.extras["clock"] == Clock.SOLVER


def test_daqp_through_qpsolvers_is_labelled_wrapper(monkeypatch):
    """qpsolvers drops DAQP's own times: the internal time is qpsolvers' timer."""
    tr, solutions = _captured_loop(monkeypatch, "daqp")
    np.testing.assert_array_equal(tr.internal_time, [s.solve_time for s in solutions])
    assert tr.extras["clock"] == Clock.WRAPPER


def _loop_row(solver: str, clock: str | None, internal: float = 1e-3) -> dict:
    row = {"kind": "track", "scenario": "s", "solver": solver, "tier": str(Tier.PYTHON_API)}
    row.update(status="ok", steps=10, total_time=2e-3, internal_total=internal, repeat=0)
    if clock is not None:
        row["clock"] = clock
    return row


def test_timing_table_labels_the_solver_internal_rows_with_their_clock():
    rows = [
        _loop_row("clarabel", "solver"),
        _loop_row("daqp", "wrapper"),
        {**_loop_row("quadprog", None)},  # a record from before the label: a wrapper's time
        {**_loop_row("osqp", "solver"), "repeat": 0},
        {**_loop_row("osqp", "wrapper"), "repeat": 1},  # one repeat of another clock
    ]
    table = timing_table(pd.DataFrame(rows))
    internal = table[table["tier"] == Tier.SOLVER_INTERNAL].set_index("solver")["clock"]
    assert internal.to_dict() == {
        "clarabel": "solver",
        "daqp": "wrapper",
        "quadprog": "wrapper",
        "osqp": "wrapper",
    }
    assert table[table["tier"] == Tier.PYTHON_API]["clock"].isna().all()


def test_the_reports_tier_legend_names_every_solver_with_a_kernel():
    """One legend of the tiers (rmpbench.words.TIER_LEGEND), rendered by the report: its
    compiled tier names each registered solver that has a kernel (the registry's word, not
    the legend's), or the six PLPE methods as one."""
    from rmpbench.registry import available_solvers, get_solver
    from rmpbench.report.markdown import _LEGEND
    from rmpbench.words import PLPE_METHODS, TIER_LEGEND, TIERS, Family

    compiled = TIER_LEGEND[Tier.COMPILED]
    kernels = [n for n in available_solvers() if getattr(get_solver(n), "has_kernel", False)]
    assert set(PLPE_METHODS) <= set(kernels) and "dual-newton" in kernels
    for name in kernels:
        if get_solver(name).family != Family.PLPE:
            assert name in compiled, name
    assert "six PLPE methods" in compiled
    for tier in TIERS:
        assert f"`{tier}`: {TIER_LEGEND[tier]}." in _LEGEND
