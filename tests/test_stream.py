"""The subproblem stream and solve_along: one pass, one success rule, both tiers."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.reference import reference_qp
from rmpbench.registry import available_solvers, solve_qp
from rmpbench.scenario import load_scenario
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, solve_along, subproblems


@pytest.fixture(scope="module")
def stream():
    return subproblems(load_scenario("five_star_joint5_limit", tau=0.02))


def test_stream_round_trips_through_npz(tmp_path):
    stream = subproblems(load_scenario("five_star", tau=0.01), stride=10)
    stream.save(tmp_path / "s.npz")
    back = SubproblemStream.load(tmp_path / "s.npz")
    assert len(back) == len(stream)
    assert sorted(back.fields()) == sorted(stream.fields())
    for field in ("H", "c", "J", "rdot", "lb", "ub", "x_ref", "dual_ref", "active", "step"):
        assert np.array_equal(back.fields()[field], stream.fields()[field])
    assert np.array_equal(back.step, np.arange(0, 1500, 10))
    ref = reference_qp(back.qp(3))
    assert np.allclose(ref.x, back.x_ref[3], atol=1e-12)


def test_compiled_pass_matches_the_verified_optima_warm_and_cold(stream):
    warm = solve_along(stream, "E47", "high", warm=True)
    cold = solve_along(stream, "E47", "high", warm=False)
    assert warm.tier == cold.tier == "compiled"
    for along in (warm, cold):
        assert np.all(along.passed)
        assert np.max(np.abs(along.x - stream.x_ref)) <= 1e-8
    # a warm start from the previous step's answer needs fewer iterations than a cold one
    assert warm.iterations.sum() < cold.iterations.sum()
    # and a single solve through the Python API lands on the same optimum
    sol = solve_qp("E47", stream.qp(7), preset="high")
    assert np.max(np.abs(sol.x - stream.x_ref[7])) <= 1e-8


def test_success_rule_is_solved_and_within_success_tol(stream):
    along = solve_along(stream, "M3", "paper", warm=True)
    errors = np.max(np.abs(along.x - stream.x_ref), axis=1)
    expected = (along.status == Status.SOLVED) & (errors <= 1e-3)
    assert np.array_equal(along.passed, expected)
    assert along.summary()["success_rate"] == pytest.approx(expected.mean())


def test_python_api_pass_scores_a_backend_alike(stream):
    along = solve_along(stream, "daqp", "high", sel=slice(0, 40))
    assert along.tier == "python-api"
    assert np.all(along.passed)
    assert np.max(along.x_error) <= 1e-9
    assert np.all(along.time_s > 0) and np.all(np.isfinite(along.internal_s))


@pytest.mark.parametrize("solver", ["E47", "daqp-compiled"])
def test_the_batch_on_two_threads_gives_the_verified_optima(stream, solver):
    """solve_parallel: one state and one chunk per thread; every answer is checked against
    the stream's verified optimum (a bug in the chunk bounds leaves QPs unsolved or writes
    one chunk's answers into another's rows)."""
    from rmpbench.compiled.loop import solve_parallel
    from rmpbench.presets import load_preset
    from rmpbench.registry import get_solver

    if solver not in available_solvers():
        pytest.skip(f"{solver} is not available here")
    arrays = stream.arrays()
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    settings = load_preset("high").settings_for(solver)
    states = tuple(get_solver(solver).state(n, m, settings, warm=False) for _ in range(2))
    U = np.zeros((K, n + m))
    status = np.full(K, -1, dtype=np.int64)
    iterations = np.full(K, -1, dtype=np.int64)
    solve_parallel(states, *arrays, U, status, iterations)
    assert np.all(status == Status.SOLVED)
    assert np.max(np.abs(U[:, :n] - stream.x_ref)) <= 1e-8
