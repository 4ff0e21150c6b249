"""Rankings at accuracy, the verdict and the time–accuracy front (rmpbench.verdict): a time
counts only where its answers are within success_tol (issue: the verdict)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rmpbench.front import pareto
from rmpbench.metrics import shifted_geometric_mean
from rmpbench.report.overview import sentence
from rmpbench.verdict import FAIL_US, SHIFT_US, Accuracy, Verdict, ranking, tier_verdict

ACC = Accuracy(tol=1e-6, share=0.99)
SCENARIOS = [f"s{i}" for i in range(7)]


def verdict_lines(rankings, acc, scenarios, families=None) -> list[str]:
    """The verdict sentences of made-up rankings (tier → ranking)."""
    families = families or {}
    tiers = {t: tier_verdict(t, r, families) for t, r in rankings.items()}
    v = Verdict(acc, None, (), tuple(f"s{i}" for i in range(scenarios)), tiers,
                pd.DataFrame(), (), families)  # fmt: skip
    return [sentence(v, tv) for tv in tiers.values()]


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
    from rmpbench.front import front_candidates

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
    f = front_candidates(timing, tracking, xval, scenarios).set_index("solver")
    assert f.loc["loose", "err_worst"] == np.inf
    assert not f.loc["loose", "on_front"]  # no accuracy to offer
    assert f.loc["exact", "on_front"]


# ------------------------------------------- every scenario counts for every solver (#26)


def test_a_failed_loop_without_a_time_is_charged_not_dropped():
    """The fastest solver on s0..s5 whose loop failed on s6 (so: no internal time there) is
    not crowned: s6 is charged with the loop's reason."""
    t, tr, xv = _tables({"liar": (0.1, {}), "honest": (0.3, {})}, tier="solver-internal")
    tr["tier"] = "python-api"
    t = t[~((t.solver == "liar") & (t.scenario == "s6"))]
    tr.loc[(tr.solver == "liar") & (tr.scenario == "s6"), ["status", "failed_steps"]] = [
        "failed",
        3,
    ]
    r = ranking(t, tr, xv, "solver-internal", ACC, SCENARIOS).set_index("solver")
    liar = r.loc["liar"]
    assert not liar.ranked and r.loc["honest"].ranked
    assert np.isnan(liar.us["s6"]) and liar.reasons["s6"] == "closed loop failed (3 steps unsolved)"
    charged = shifted_geometric_mean(np.array([0.1] * 6 + [FAIL_US]) * 1e-6, SHIFT_US * 1e-6)
    assert liar.sgm_us == pytest.approx(charged * 1e6)
    (line,) = verdict_lines({"solver-internal": r.reset_index()}, ACC, 7)
    assert "the fastest is `honest`" in line


def test_a_missing_record_or_an_error_is_charged():
    t, tr, xv = _tables({"dual-newton": (0.1, {}), "E47": (0.2, {}), "daqp": (0.5, {})})
    # dual-newton's repeat-0 record of s2 is gone (its timing from the other repeats stays)
    tr = tr[~((tr.solver == "dual-newton") & (tr.scenario == "s2"))]
    # E47's case on s4 ended in error (a worker that died twice): no time, an error row
    t = t[~((t.solver == "E47") & (t.scenario == "s4"))]
    err = (tr.solver == "E47") & (tr.scenario == "s4")
    tr.loc[err, "status"] = "error"
    tr.loc[err, "message"] = "KilledWorker: the worker died twice"
    r = ranking(t, tr, xv, "compiled", ACC, SCENARIOS, ["osqp"]).set_index("solver")
    assert r.loc["dual-newton"].reasons["s2"] == "no closed-loop record"
    assert r.loc["E47"].reasons["s4"] == "closed loop error: KilledWorker: the worker died twice"
    # a solver of the tier with no row anywhere is charged on every scenario
    assert set(r.loc["osqp"].reasons.values()) == {"no closed-loop record"}
    assert list(r.index[r.ranked]) == ["daqp"]
    assert list(r.index) == ["daqp", "dual-newton", "E47", "osqp"]


def test_a_scenario_absent_from_every_table_still_counts():
    t, tr, xv = _tables({"a": (0.1, {})})
    r = ranking(t, tr, xv, "compiled", ACC, [*SCENARIOS, "s7"]).iloc[0]
    assert not r.ranked and r.reasons["s7"] == "no closed-loop record" and np.isnan(r.us["s7"])


@pytest.mark.parametrize(
    ("failed", "inaccurate", "why"),
    [
        (10, 10, ""),  # 10 of 2000 applied but inaccurate: 0.5 % ≤ 1 %
        (20, 20, ""),  # exactly 1 %
        (30, 30, "closed loop: 30 of 2000 steps inaccurate"),
        (11, 10, "closed loop failed (1 steps unsolved)"),
    ],
)
def test_inaccurate_steps_follow_the_streams_share_and_failed_steps_never(failed, inaccurate, why):
    t, tr, xv = _tables({"a": (0.1, {})})
    tr["steps"] = 2000
    tr["inaccurate_steps"] = 0
    tr.loc[tr.scenario == "s0", ["status", "failed_steps", "inaccurate_steps"]] = [
        "failed",
        failed,
        inaccurate,
    ]
    assert ranking(t, tr, xv, "compiled", ACC).iloc[0].reasons["s0"] == why


def test_a_share_just_under_the_rule_never_reads_as_meeting_it():
    t, tr, xv = _tables({"a": (0.1, {"s0": 0.989})})
    assert ranking(t, tr, xv, "compiled", ACC).iloc[0].reasons["s0"] == (
        "98.9% of answers within 1e-06"
    )


def test_a_wrapper_clock_is_not_ranked_beside_the_solvers_own():
    t, tr, xv = _tables({"own": (0.5, {}), "wrapped": (0.1, {})}, tier="solver-internal")
    tr["tier"] = "python-api"
    t["clock"] = np.where(t.solver == "wrapped", "wrapper", "solver")
    r = ranking(t, tr, xv, "solver-internal", ACC).set_index("solver")
    assert r.loc["own"].ranked and not r.loc["wrapped"].ranked
    assert r.loc["wrapped"].reason == "times by a wrapper's clock, not the solver's own"


def test_a_merged_run_ranks_one_hosts_times_with_that_hosts_answers():
    """Host vm (the most timing rows) measured daqp-compiled's answers at 50 % within tol,
    host hostB at 100 %: the ranking of vm's times uses vm's answers."""
    from rmpbench.results import Results
    from rmpbench.verdict import verdict

    tables = {}
    for name, frames in zip(("timing", "tracking", "xval"), _tables({"daqp-compiled": (0.3, {}),
                            "E47": (0.6, {})}), strict=True):  # fmt: skip
        vm = frames.assign(host="vm")
        other = frames.assign(host="hostB")
        if name == "xval":
            vm.loc[vm.solver == "daqp-compiled", "success_rate"] = 0.5
        if name == "timing":  # vm holds the most rows: one more scenario's times
            other = other[other.scenario != "s6"]
        tables[name] = pd.concat([vm, other], ignore_index=True)
    tables["xval"]["success_tol"] = ACC.tol
    tables["cases"] = pd.DataFrame()
    config = {"scenarios": SCENARIOS, "verdict_success": 0.99}
    v = verdict(Results(None, config, {}, tables))
    assert v.host == "vm" and set(v.hosts) == {"vm", "hostB"}
    r = v.rankings["compiled"].set_index("solver")
    assert not r.loc["daqp-compiled"].ranked
    assert r.loc["daqp-compiled"].reasons["s0"] == "50% of answers within 1e-06"
    assert v.tiers["compiled"].fastest[0] == "E47"


def test_the_front_places_a_loose_point_at_its_measured_error():
    """A loose point (answers far off, but every answer measured, and its loop applied
    them: inaccurate, not failed) is drawn at its worst error and is on the front as the
    fastest; a point with an answer missing or a failed step is drawn but never on it."""
    from rmpbench.front import front_candidates

    pts = {  # solver: (µs, worst error, failed steps, inaccurate steps, answers missing)
        "loose": (0.1, 4e-2, 900, 900, 0),
        "exact": (1.0, 1e-15, 0, 0, 0),
        "holey": (0.05, 1e-9, 0, 0, 3),
        "broken": (0.07, 1e-9, 5, 4, 0),
    }
    timing = pd.DataFrame([{"scenario": "a", "solver": s, "tier": "compiled", "point": "",
                            "us_per_step": p[0]} for s, p in pts.items()])  # fmt: skip
    tracking = pd.DataFrame([{"scenario": "a", "solver": s, "tier": "compiled", "point": "",
                              "status": "failed" if p[2] else "ok", "failed_steps": p[2],
                              "inaccurate_steps": p[3]} for s, p in pts.items()])  # fmt: skip
    xval = pd.DataFrame([{"scenario": "a", "solver": s, "point": "", "x_error_worst": p[1],
                          "x_error_p99": p[1], "success_rate": 0.5, "answers_missing": p[4]}
                         for s, p in pts.items()])  # fmt: skip
    f = front_candidates(timing, tracking, xval, ["a"]).set_index("solver")
    assert f.loc["loose", "err_worst"] == 4e-2 and f.loc["loose", "on_front"]
    assert f.loc["exact", "on_front"]
    assert f.loc["holey", "missing"] == 3 and not f.loc["holey", "on_front"]
    assert not f.loc["broken", "clean"] and not f.loc["broken", "on_front"]


def test_a_name_with_backticks_or_html_cannot_break_the_verdicts_code_span():
    from markdown_it import MarkdownIt

    t, tr, xv = _tables({"a`b<i>": (0.1, {}), "c": (0.2, {"s0": 0.5})})
    (line,) = verdict_lines({"compiled": ranking(t, tr, xv, "compiled", ACC)}, ACC, 7)
    html = MarkdownIt("commonmark", {"html": False}).renderInline(line)
    assert "<code>a`b&lt;i&gt;</code>" in html and "<i>" not in html


def test_the_fronts_time_is_the_shifted_geometric_mean_at_the_run_profiles_shift():
    """One shifted geometric mean, its shift the run profile's sgm_shift (read here from the
    TOML file itself): the front's µs over two scenarios is √((a + s)(b + s)) − s."""
    import math
    import tomllib

    from rmpbench.data import data_dir
    from rmpbench.front import front_candidates
    from rmpbench.metrics import profile_sgm_shift

    raw = tomllib.loads((data_dir("solvers") / "run" / "default.toml").read_text())
    shift_s = raw["run"]["sgm_shift"]
    assert profile_sgm_shift() == shift_s
    a_us, b_us = 2.0, 50.0
    row = {"solver": "m", "point": ""}
    timing = pd.DataFrame(
        {**row, "scenario": sc, "tier": "compiled", "us_per_step": us}
        for sc, us in (("a", a_us), ("b", b_us))
    )
    answers = {"x_error_worst": 1e-9, "x_error_p99": 1e-9, "success_rate": 1.0}
    xval = pd.DataFrame({**row, **answers, "scenario": sc, "answers_missing": 0} for sc in "ab")
    f = front_candidates(timing, pd.DataFrame(), xval, ["a", "b"])
    s_us = shift_s * 1e6
    expected = math.sqrt((a_us + s_us) * (b_us + s_us)) - s_us
    assert f.loc[0, "us"] == pytest.approx(expected, rel=1e-12)
    assert shifted_geometric_mean([a_us * 1e-6, b_us * 1e-6]) == pytest.approx(expected * 1e-6)
