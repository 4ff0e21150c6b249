"""Budgets that hold: a loop or a stream pass stops at its budget wherever it is on the path.

The solver here is daqp-compiled's kernel wrapped in a numba plug-in kernel that, from its
FAST_CALLS-th call of a state on, busy-waits some SPIN dependent multiply-adds (a few ms)
after each solve: fast in the warm-up from which a loop's duration is projected, slow
later, as M3 is on five_star_joint5_limit. 15 000 steps of it take tens of seconds on any
machine, far beyond the budgets of these tests (0.2 s), so every loop and pass here must
stop at its budget; nothing asserts a time, only what ran (steps, flags, loops run).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np
import pytest
from numba import njit

from rmpbench.cases import Case, CaseSettings, Kind, run_case, steps_file, stream_file
from rmpbench.compiled.kernels import kernel_of, register_kernel
from rmpbench.compiled.loop import BUDGET_EVERY
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.grid import Point
from rmpbench.registry import get_solver, register, unregister
from rmpbench.scenario import scenario_source
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, solve_along, subproblems
from rmpbench.tracking import track
from rmpbench.words import CaseStatus, Family

FAST_CALLS = 48
SPIN = 2_000_000
BUDGET = 0.2
SCENARIO = "five_star"
INNER = "daqp-compiled"

_INNER_KERNEL = kernel_of(type(get_solver(INNER).state(6, 3, {})))


class SlowState(NamedTuple):
    """daqp-compiled's state, a count of this state's calls and the spin's sink."""

    inner: Any
    calls: np.ndarray
    sink: np.ndarray
    info: np.ndarray


@njit(inline="always")
def slow_kernel(state, qp, U):
    """daqp-compiled's answer, then from call FAST_CALLS on a spin of SPIN steps."""
    status, iterations = _INNER_KERNEL(state.inner, qp, U)
    state.calls[0] += 1
    if state.calls[0] > FAST_CALLS:
        x = state.sink[0]
        for _ in range(SPIN):
            x = x * 0.999999 + 1e-7
        state.sink[0] = x
    return status, iterations


register_kernel(SlowState, slow_kernel)

#: every state made, in order: a loop or pass per state
STATES: list[SlowState] = []


def _slow_state(n, m, settings, H=None, warm=True) -> SlowState:
    inner = get_solver(INNER).state(n, m, {}, H=H, warm=warm)
    state = SlowState(inner, np.zeros(1, dtype=np.int64), np.zeros(1), inner.info)
    STATES.append(state)
    return state


@pytest.fixture(scope="module")
def slow():
    register(CompiledSolver("slow-later", Family.NUMBA_PLUGIN, {}, _slow_state), replace=True)
    yield "slow-later"
    unregister("slow-later")


@pytest.fixture(scope="module")
def source():
    return scenario_source(SCENARIO)


def _calls(states) -> list[int]:
    return [int(s.calls[0]) for s in states]


def _check_sampled(steps: int, total: int, status: np.ndarray) -> None:
    """A loop stopped by its deadline: fewer steps than the path, a multiple of the check's
    interval, every step it ran solved and none NOT_RUN."""
    assert FAST_CALLS < steps < total
    assert steps % BUDGET_EVERY == 0
    assert status.shape == (steps,)
    assert np.all(status == Status.SOLVED)


@pytest.mark.parametrize("record_times", [False, True])
def test_compiled_loop_stops_at_its_budget(slow, source, record_times):
    """The compiled loop, timed per step or not, stops at its deadline wherever it is."""
    sc = source.load()
    track(sc, slow, preset="high", tier="compiled", max_steps=20)  # compile outside the budget
    STATES.clear()
    tr = track(sc, slow, preset="high", tier="compiled", budget=BUDGET, record_times=record_times)
    _check_sampled(tr.steps, sc.steps, tr.status)
    assert _calls(STATES) == [tr.steps]  # one loop, which ran exactly the steps it holds
    assert tr.theta.shape[0] == tr.t.shape[0] == tr.r_actual.shape[0] == tr.steps + 1
    assert not tr.failed and tr.message == ""
    assert np.all(np.isfinite(tr.step_time)) == record_times
    # the steps it ran are the first steps of the whole path: the same loop, capped there
    capped = track(sc, slow, preset="high", tier="compiled", max_steps=tr.steps)
    np.testing.assert_array_equal(capped.theta, tr.theta)


def test_python_api_loop_stops_at_its_budget_not_its_time_limit(slow, source):
    """The python-api loop stops at its budget; that is no time limit: no NOT_RUN step."""
    sc = source.load()
    track(sc, slow, preset="high", tier="python-api", max_steps=20)
    tr = track(sc, slow, preset="high", tier="python-api", budget=BUDGET, time_limit=600.0)
    assert 1 <= tr.steps < sc.steps  # checked every step (the solver keeps its state's count)
    assert tr.status.shape == (tr.steps,) and tr.theta.shape[0] == tr.steps + 1
    assert np.all(tr.status == Status.SOLVED)
    assert "time limit" not in tr.message and not tr.failed


def _track_case(s: CaseSettings, slow: str, source, monkeypatch, one_pass: bool):
    monkeypatch.setattr(CaseSettings, "one_timed_pass", lambda self, steps, per: one_pass)
    case = Case(Kind.TRACK, SCENARIO, slow, "compiled", Point())
    STATES.clear()
    out = run_case(s, case, source)
    return out["row"], out["files"][steps_file(case)]


@pytest.mark.parametrize("one_pass", [False, True])
def test_track_case_past_its_budget_is_sampled_with_one_pass(slow, source, monkeypatch, one_pass):
    """A track case whose loop slows down after the warm-up is sampled at the steps it ran
    (not failed, not a time limit, no drift) and gets no second timing pass: its loops are
    the two warm-up passes and one loop of exactly its steps; with the per-step clock on in
    that pass (one_pass) it has latencies, else they are NaN."""
    # min_steps past the path: the projection never caps the loop, only its budget stops it
    s = CaseSettings(loop_budget=BUDGET, min_steps=10**6)
    row, arrays = _track_case(s, slow, source, monkeypatch, one_pass)
    assert row["status"] == CaseStatus.OK, row.get("message")
    assert row["sampled"] and row["steps_total"] == source.load().steps
    _check_sampled(row["steps"], row["steps_total"], arrays["status"])
    assert row["failed_steps"] == 0
    assert np.isnan(row["drift_norm"])
    assert _calls(STATES) == [20, 20, row["steps"]]
    assert np.isfinite(row["latency_p50"]) == one_pass
    assert np.all(np.isfinite(arrays["step_time"])) == one_pass


def test_track_case_that_ran_whole_gets_its_timing_pass(slow, source, monkeypatch):
    """A loop that runs whole in its budget (a short path, slow steps after FAST_CALLS
    only) still gets its second, timed pass: every step has a latency."""
    s = CaseSettings(loop_budget=600.0)
    short = CaseSettings.scenario  # T = 0.04 s at τ = 1 ms: 40 steps, all before FAST_CALLS
    monkeypatch.setattr(
        CaseSettings, "scenario", lambda self, src, p=None: _short(short(self, src, p))
    )
    row, arrays = _track_case(s, slow, source, monkeypatch, one_pass=False)
    assert not row["sampled"] and row["steps"] == 40
    assert _calls(STATES) == [20, 20, 40, 40]
    assert np.all(np.isfinite(arrays["step_time"]))


def _short(sc):
    from rmpbench.scenario import with_changes

    return with_changes(sc, T=0.04)


def _long_stream(sc, K: int) -> SubproblemStream:
    """A stream of K QPs: the first QPs of ``sc``'s stream, repeated."""
    base = subproblems(sc, max_steps=8)
    reps = -(-K // len(base))
    fields = {}
    for name, value in base.fields().items():
        fields[name] = value if name == "theta" else np.concatenate([value] * reps)[:K]
    return SubproblemStream.from_fields(base.scenario, fields)


def test_stream_pass_and_xval_stop_at_their_budget(slow, source):
    """The compiled stream pass stops at its budget: the result holds the QPs it solved, the
    xval case marks itself sampled with those QPs' indices and scores them all."""
    sc = source.load()
    K = 4000
    stream = _long_stream(sc, K)
    along = solve_along(stream, slow, "high", budget=BUDGET)
    _check_sampled(along.status.shape[0], K, along.status)
    assert np.all(along.passed)
    case = Case(Kind.XVAL, SCENARIO, slow)
    arrays = {"scenario": np.array(SCENARIO)}
    arrays.update(stream.fields())
    result = {"row": {}, "files": {stream_file(case): arrays}}
    s = CaseSettings(xval_budget=BUDGET)
    out = run_case(s, case, source, result)
    row, kept = out["row"], out["files"][steps_file(case)]
    assert row["status"] == CaseStatus.OK, row.get("message")
    assert row["sampled"] and row["stream_problems"] == K
    assert row["problems"] == kept["k"].size < K
    np.testing.assert_array_equal(kept["k"], np.arange(kept["k"].size))  # every QP, first ones
    assert row["success_rate"] == 1.0


class FreshSlowState(NamedTuple):
    """SlowState's fields as a type of its own: its loop and pass are compiled afresh."""

    inner: Any
    calls: np.ndarray
    sink: np.ndarray
    info: np.ndarray


register_kernel(FreshSlowState, slow_kernel)


def _fresh_state(n, m, settings, H=None, warm=True) -> FreshSlowState:
    inner = get_solver(INNER).state(n, m, {}, H=H, warm=warm)
    return FreshSlowState(inner, np.zeros(1, dtype=np.int64), np.zeros(1), inner.info)


@pytest.mark.parametrize("kind", ["pass", "loop"])
def test_a_compile_does_not_spend_the_budget(source, kind):
    """A first pass or loop of a state type this process never compiled: its compile (seconds,
    far over BUDGET) happens before the budget starts, so the fast first FAST_CALLS solves
    all run and the budget stops it in the slow part, as on a warm process."""
    name = f"slow-fresh-{kind}"
    register(CompiledSolver(name, Family.NUMBA_PLUGIN, {}, _fresh_state), replace=True)
    try:
        sc = source.load()
        if kind == "pass":
            stream = _long_stream(sc, 4000)
            start = time.perf_counter()
            along = solve_along(stream, name, "high", budget=BUDGET)
            steps, status = along.status.shape[0], along.status
        else:
            start = time.perf_counter()
            tr = track(sc, name, preset="high", tier="compiled", budget=BUDGET)
            steps, status = tr.steps, tr.status
        took = time.perf_counter() - start
    finally:
        unregister(name)
    assert took > 2 * BUDGET  # it compiled: this call took longer than the budget allows
    _check_sampled(steps, 4000 if kind == "pass" else sc.steps, status)
