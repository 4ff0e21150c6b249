"""The cases of a run (rmpbench.cases): keys that no two cases share, the time budgets, and
the case status read from a loop's per-step statuses."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rmpbench.cases import (
    TIMED_PASS_STEP,
    Case,
    CaseSettings,
    Kind,
    case_status,
    steps_file,
    stream_file,
)
from rmpbench.grid import Point
from rmpbench.status import Status
from rmpbench.words import CaseStatus, Tier

#: scenario names may hold "__", "=" and "%" (file stems); solver names not "__" (naming) but
#: "=", "%" and "_" at either end (issue 28, item 7: a plug-in named "tol=0.01"); a preset
#: is any name.
scenarios = st.text("ab_=%", min_size=1, max_size=7)
solvers = st.text("ab_=%", min_size=1, max_size=5).filter(lambda s: "__" not in s)
points = st.one_of(
    st.sampled_from([Point(), Point.of(lam=2), Point.of(tol=1e-6, preset="high")]),
    st.builds(lambda p: Point.of(preset=p), st.text("ab_=%", min_size=1, max_size=4)),
)
cases = st.builds(
    Case,
    st.sampled_from(list(Kind)),
    scenarios,
    solvers,
    st.sampled_from([Tier.COMPILED, Tier.PYTHON_API]),
    points,
    st.integers(0, 2),
)


def _identity(c: Case) -> tuple:
    """What makes a case: the fields its kind uses."""
    if c.kind == Kind.STREAM:
        return (c.kind, c.scenario, c.point.scenario_part())
    if c.kind == Kind.XVAL:
        return (c.kind, c.scenario, c.solver, c.point)
    return (c.kind, c.scenario, c.solver, c.tier, c.point, c.repeat)


@settings(max_examples=500, deadline=None)
@given(st.lists(cases, min_size=2, max_size=30))
def test_two_different_cases_never_share_a_key(batch):
    seen: dict[str, tuple] = {}
    for c in batch:
        assert seen.setdefault(c.key, _identity(c)) == _identity(c), c.key


def test_a_scenario_named_like_a_grid_point_keeps_its_own_key():
    named = Case(Kind.STREAM, "p__lam=2.0")
    at_point = Case(Kind.STREAM, "p", point=Point.of(lam=2))
    assert named.key == "stream__p%5F%5Flam%3D2.0" and at_point.key == "stream__p__lam=2.0"


def test_files_follow_the_keys():
    c = Case(Kind.XVAL, "four_petals", "E47", point=Point.of(lam=2, tol=1e-6))
    assert stream_file(c) == "streams/four_petals__lam=2.0.npz"
    assert steps_file(c) == "steps/xval__four_petals__E47__lam=2.0__tol=1e-06.npz"
    t = Case(Kind.TRACK, "four_petals", "E47", Tier.COMPILED)
    assert steps_file(t) == "steps/track__four_petals__E47__compiled.npz"


def test_a_loop_over_budget_runs_its_first_steps_and_a_stream_every_jth_qp():
    s = CaseSettings(loop_budget=2.0, xval_budget=3.0, min_steps=50, python_api_steps=2000)
    assert s.loop_steps(15000, 1e-6, Tier.COMPILED) == 15000  # 15 ms: within the budget
    assert s.loop_steps(15000, 13e-3, Tier.COMPILED) == 153  # M3 at high: 2 s / 13 ms
    assert s.loop_steps(15000, 1e-1, Tier.COMPILED) == 50  # never fewer than min_steps
    assert s.loop_steps(15000, 1e-4, Tier.PYTHON_API) == 2000  # python-api: first 2000
    assert s.loop_steps(15000, 2e-3, Tier.PYTHON_API) == 1000  # ... within the budget
    assert s.loop_steps(30, 1.0, Tier.COMPILED) == 30  # min_steps capped by the loop
    assert s.loop_steps(100, math.nan, Tier.COMPILED) == 100
    assert s.xval_every(1500, 1e-3) == 1  # 1.5 s
    assert s.xval_every(1500, 13e-3) == 7  # 19.5 s: every 7th QP, 2.8 s
    full = CaseSettings(loop_budget=math.inf, python_api_steps=0)
    assert full.loop_steps(15000, 1.0, Tier.PYTHON_API) == 15000


def test_the_case_status_is_read_from_the_steps():
    ok = np.full(5, Status.SOLVED)
    assert case_status(ok) == CaseStatus.OK
    failed = ok.copy()
    failed[2] = Status.INACCURATE
    assert case_status(failed) == CaseStatus.FAILED
    stopped = failed.copy()
    stopped[3:] = Status.NOT_RUN
    assert case_status(stopped) == CaseStatus.TIME_LIMIT


def test_a_slow_or_long_compiled_loop_is_timed_in_its_one_pass():
    """Two passes (untimed, then timed per step) only when both fit the budget and the
    clock's 40 ns would be more than 0.4 % of a step (a step under TIMED_PASS_STEP)."""
    s = CaseSettings(loop_budget=2.0)
    assert TIMED_PASS_STEP == 10e-6
    assert not s.one_timed_pass(15000, 5e-6)  # two passes of 75 ms
    assert not s.one_timed_pass(15000, 9e-6)  # two passes of 0.135 s: 0.27 s
    assert s.one_timed_pass(15000, 10e-6)  # the clock is 0.4 % of the step
    assert s.one_timed_pass(120000, 9e-6)  # two passes of 1.08 s do not fit 2 s
    assert s.one_timed_pass(100, math.nan)
    assert not CaseSettings(loop_budget=math.inf).one_timed_pass(120000, 9e-6)
