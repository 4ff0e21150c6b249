"""Rankings at accuracy, the verdict and the time–accuracy front (rmpbench.verdict): a time
counts only where its answers are within success_tol (issue: the verdict)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rmpbench.metrics import shifted_geometric_mean
from rmpbench.verdict import FAIL_US, SHIFT_US, Accuracy, pareto, ranking, verdict_lines

ACC = Accuracy(tol=1e-6, share=0.99)
SCENARIOS = [f"s{i}" for i in range(7)]


def _tables(solvers: dict[str, tuple[float, dict[str, float]]], tier="compiled"):
    """timing, tracking and xval tables of a made-up run: solver → (µs per step on every
    scenario, {scenario: share of answers within success_tol} where it is not 1)."""
    timing, tracking, xval = [], [], []
    for solver, (us, success) in solvers.items():
        for sc in SCENARIOS:
            timing.append({"scenario": sc, "solver": solver, "tier": tier, "us_per_step": us})
            tracking.append({"scenario": sc, "solver": solver, "tier": tier, "status": "ok",
                             "failed_steps": 0})  # fmt: skip
            xval.append({"scenario": sc, "solver": solver, "success_rate": success.get(sc, 1.0)})
    return pd.DataFrame(timing), pd.DataFrame(tracking), pd.DataFrame(xval)


def test_the_fastest_solver_missing_the_tolerance_on_5_percent_is_not_crowned():
    missing = dict.fromkeys(SCENARIOS, 0.95)
    t, tr, xv = _tables({"fast": (0.3, missing), "exact": (0.5, {}), "slow": (1.0, {})})
    r = ranking(t, tr, xv, "compiled", ACC)
    assert list(r.solver) == ["exact", "slow", "fast"]
    assert list(r.ranked) == [True, True, False]
    reason = r.set_index("solver").loc["fast", "reason"]
    assert reason == "7 of 7 scenarios miss it; s0: 95% of answers within 1e-06"
    assert r.set_index("solver").loc["slow", "x_best"] == pytest.approx(2.0)
    (line,) = verdict_lines({"compiled": r}, ACC, len(SCENARIOS))
    assert "the fastest is `exact` at 0.5 µs per step" in line
    assert "then `slow` (×2)" in line
    assert "Not ranked: `fast` (7 of 7 scenarios miss it; s0: 95% of answers" in line
    assert "‖x − x*‖∞ ≤ 1e-06 on ≥ 99% of the QPs of each of the 7 scenarios" in line


def test_a_solver_accurate_on_six_scenarios_is_marked_and_charged_on_the_seventh():
    t, tr, xv = _tables({"six": (0.2, {"s6": 0.5}), "seven": (3.0, {})})
    r = ranking(t, tr, xv, "compiled", ACC).set_index("solver")
    six = r.loc["six"]
    assert [sc for sc, why in six.reasons.items() if why] == ["s6"]
    assert not six.ranked and r.loc["seven"].ranked
    # the seventh scenario is charged FAIL_US, the six others count at their time
    charged = shifted_geometric_mean(np.array([0.2] * 6 + [FAIL_US]) * 1e-6, SHIFT_US * 1e-6)
    assert six.sgm_us == pytest.approx(charged * 1e6)
    assert six.sgm_us > r.loc["seven"].sgm_us  # the fast but inaccurate one comes after
    assert list(r.index) == ["seven", "six"]


def test_a_closed_loop_with_unsolved_steps_does_not_count():
    t, tr, xv = _tables({"a": (0.2, {}), "b": (0.4, {})})
    tr.loc[(tr.solver == "a") & (tr.scenario == "s3"), ["status", "failed_steps"]] = ["failed", 7]
    r = ranking(t, tr, xv, "compiled", ACC).set_index("solver")
    assert r.loc["a", "reasons"]["s3"] == "closed loop failed (7 steps unsolved)"
    assert not r.loc["a", "ranked"] and r.loc["b", "ranked"]


def test_the_solver_internal_tier_takes_its_loops_from_the_python_api_runs():
    t, tr, xv = _tables({"a": (0.2, {})}, tier="solver-internal")
    tr["tier"] = "python-api"
    tr.loc[tr.scenario == "s0", "status"] = "time_limit"
    r = ranking(t, tr, xv, "solver-internal", ACC)
    assert r.iloc[0].reasons["s0"].startswith("closed loop time_limit")


def test_the_computed_front_equals_the_known_front():
    #        us    error  usable
    points = [
        (0.5, 1e-2, True),  # front: fastest
        (1.0, 1e-3, True),  # front
        (3.0, 1e-4, True),  # dominated by (2, 1e-6)
        (2.0, 1e-6, True),  # front
        (0.1, 1e-9, False),  # fast and accurate but its loop failed: not usable
        (0.2, np.inf, True),  # no answer on some QP: not usable
        (4.0, 1e-16, True),  # front: exact
        (5.0, 1e-15, True),  # as exact as (4, 1e-16) (both below 1e-14), slower: dominated
        (1.0, 1e-3, True),  # a tie with a front member: neither dominates the other
    ]
    us, err, usable = (np.array(v) for v in zip(*points, strict=True))
    on = pareto(us, err, usable)
    assert list(np.flatnonzero(on)) == [0, 1, 3, 6, 8]


def test_the_verdict_says_when_no_solver_meets_the_accuracy():
    t, tr, xv = _tables({"a": (0.2, {"s1": 0.1})})
    (line,) = verdict_lines({"compiled": ranking(t, tr, xv, "compiled", ACC)}, ACC, 7)
    assert "no solver of this tier meets that accuracy" in line and "`a`" in line


def test_general_solvers_are_read_against_the_structured_floor():
    t, tr, xv = _tables({"floor": (0.2, {}), "general": (0.5, {}), "other": (1.0, {})})
    r = ranking(t, tr, xv, "compiled", ACC)
    families = {"floor": "structured", "general": "c-library", "other": "c-library"}
    (line,) = verdict_lines({"compiled": r}, ACC, len(SCENARIOS), families)
    assert "the fastest is `floor` (structured" in line
    # SGM with shift 1 µs of a constant time is that time: 0.5 / 0.2 = 2.5
    assert "the fastest general solver is `general` at 0.5 µs per step, ×2.5 the structured" in line
    # a structured method that is not the fastest is named beside the winner
    t, tr, xv = _tables({"floor": (0.8, {}), "general": (0.4, {})})
    (line,) = verdict_lines({"compiled": ranking(t, tr, xv, "compiled", ACC)}, ACC, 7, families)
    assert line.endswith("then `floor` (×2); the structured method takes ×2 its time.")


def test_a_point_whose_answers_were_mostly_dropped_is_not_exact_on_the_front():
    from rmpbench.verdict import front_points

    scenarios = ["a"]
    timing = pd.DataFrame(
        [
            {
                "scenario": "a",
                "solver": "loose",
                "tier": "compiled",
                "point": "tol=0.01",
                "us_per_step": 0.1,
            },
            {
                "scenario": "a",
                "solver": "exact",
                "tier": "compiled",
                "point": "",
                "us_per_step": 1.0,
            },
        ]
    )
    tracking = pd.DataFrame(
        [
            {"scenario": "a", "solver": s, "tier": "compiled", "point": p, "status": "ok"}
            for s, p in (("loose", "tol=0.01"), ("exact", ""))
        ]
    )
    # 1 of 1500 answers kept (worst 0 over it), the rest failed: its p99 is inf
    xval = pd.DataFrame(
        [
            {"scenario": "a", "solver": "loose", "point": "tol=0.01", "x_error_worst": 0.0,
             "x_error_p99": np.inf, "success_rate": 1 / 1500},
            {"scenario": "a", "solver": "exact", "point": "", "x_error_worst": 1e-15,
             "x_error_p99": 1e-15, "success_rate": 1.0},
        ]
    )  # fmt: skip
    f = front_points(timing, tracking, xval, scenarios).set_index("solver")
    assert f.loc["loose", "err_worst"] == np.inf
    assert not f.loc["loose", "on_front"]  # no accuracy to offer
    assert f.loc["exact", "on_front"]
