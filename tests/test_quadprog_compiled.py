"""quadprog-compiled (quadprog's qpgen2_ called from numba) against independent values: the
KKT-verified references, quadprog's own Python call, a known infeasible problem and DAQP's
closed loop."""

from __future__ import annotations

import numpy as np
import pytest

import rmpbench
from rmpbench.backends import quadprog_compiled as qc
from rmpbench.backends.quadprog_compiled import checks as qchecks
from rmpbench.backends.quadprog_compiled.qpgen2 import LIBRARY, inverse_factor, qpgen2_address
from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.loop import solve_one
from rmpbench.compiled.solver import Unavailable
from rmpbench.presets import load_preset
from rmpbench.problem import make_qp
from rmpbench.registry import solve_qp, unregister
from rmpbench.scenario import load_scenario
from rmpbench.status import Status
from rmpbench.tracking import track

NAME = "quadprog-compiled"
REASON = qc.check_library()
needs_quadprog = pytest.mark.skipif(REASON is not None, reason=f"{NAME}: {REASON}")


@pytest.fixture(scope="module")
def solver():
    if REASON is not None:
        pytest.skip(f"{NAME}: {REASON}")
    # (asking for the names fills the registry: an entry made then is put back afterwards)
    previous = rmpbench.get_solver(NAME) if NAME in rmpbench.available_solvers() else None
    entry = qc.make_solver()
    rmpbench.register(entry, replace=True)
    yield entry
    unregister(NAME)
    if previous is not None:
        rmpbench.register(previous)


def _step(qp) -> StepQP:
    return StepQP(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)


def _cold(solver, qp, U=None):
    """One cold solve (H factorised by qpgen2_) through the compiled entry point."""
    state = solver.state(qp.n, qp.m, {}, H=qp.H, warm=False)
    U = np.zeros(qp.n + qp.m) if U is None else U
    status, iterations = solve_one(state, _step(qp), U)
    return Status(status), int(iterations), U


def _quadprog_python(qp):
    import quadprog

    C = np.vstack([qp.J, np.eye(qp.n), -np.eye(qp.n)]).T
    b = np.concatenate([qp.rdot, qp.lb, -qp.ub])
    x, _, _, iters, lagr, _ = quadprog.solve_qp(qp.H, -qp.c, C, b, qp.m)
    return x, lagr, iters


@pytest.mark.parametrize("family", ["rmp_problems", "random_problems"])
def test_matches_verified_reference_warm_and_cold(solver, family, request):
    problems, refs = request.getfixturevalue(family)
    for k, (qp, ref) in enumerate(zip(problems, refs, strict=True)):
        warm = solve_qp(NAME, qp, preset="high")
        assert warm.status == Status.SOLVED, (k, warm.message)
        assert np.max(np.abs(warm.x - ref.x)) <= 1e-8, k
        # the paper's sign: Hx + c = Jᵀς + ℘⁻ − ℘⁺ (eq. (15)), ς = +λ[:m]
        assert np.max(np.abs(warm.dual - ref.dual)) <= 1e-6, k
        assert warm.iterations is not None and warm.iterations >= 1
        status, iterations, U = _cold(solver, qp)
        assert status == Status.SOLVED, k
        assert np.max(np.abs(U[: qp.n] - ref.x)) <= 1e-8, k
        assert np.max(np.abs(U[qp.n :] - ref.dual)) <= 1e-6, k
        # warm (R⁻¹ passed) and cold (H factorised) agree
        assert np.max(np.abs(U - warm.U)) <= 1e-10, k
        assert iterations == warm.iterations, k


def test_equals_quadprogs_own_python_call(solver, rmp_problems, random_problems):
    for problems, _ in (rmp_problems, random_problems):
        for k, qp in enumerate(problems):
            x, lagr, iters = _quadprog_python(qp)
            sol = solve_qp(NAME, qp, preset="high")
            assert np.max(np.abs(sol.x - x)) <= 1e-10, k
            assert np.max(np.abs(sol.dual - lagr[: qp.m])) <= 1e-10, k
            assert sol.iterations == int(iters[0]), k
            status, _, U = _cold(solver, qp)
            assert status == Status.SOLVED
            assert np.max(np.abs(U[: qp.n] - x)) <= 1e-10, k


def test_infeasible_problem_is_infeasible_never_solved(solver):
    # x1 + x2 = 5 with |x| ≤ 1: no point
    qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [5.0], -np.ones(2), np.ones(2))
    sol = solve_qp(NAME, qp, preset="high")
    assert sol.status == Status.INFEASIBLE
    assert "returned 1" in sol.message
    U0 = np.array([0.25, -0.5, 3.0])
    status, _, U = _cold(solver, qp, U0.copy())
    assert status == Status.INFEASIBLE
    assert np.array_equal(U, U0)  # no answer: U left as it was
    # the peer says the same
    import quadprog

    C = np.vstack([qp.J, np.eye(2), -np.eye(2)]).T
    with pytest.raises(ValueError, match="inconsistent"):
        quadprog.solve_qp(qp.H, -qp.c, C, np.concatenate([qp.rdot, qp.lb, -qp.ub]), 1)


def test_closed_loop_matches_daqp(solver):
    sc = load_scenario("four_petals", tau=0.01)
    mine = track(sc, NAME, preset="high")
    assert mine.tier == "compiled"
    assert mine.n_failed_steps == 0
    daqp = track(sc, "daqp", preset="high")
    assert daqp.n_failed_steps == 0
    assert np.max(np.abs(mine.theta - daqp.theta)) <= 1e-9
    cold = track(sc, NAME, preset="high", warm=False)
    assert np.max(np.abs(cold.theta - mine.theta)) <= 1e-12


def test_size_change_between_calls(solver, rmp_problems, random_problems):
    big, small = rmp_problems, random_problems
    order = [(big, 0), (small, 0), (small, 1), (big, 1), (small, 2)]
    sizes = set()
    for (problems, refs), k in order:
        qp, ref = problems[k], refs[k]
        sizes.add((qp.n, qp.m))
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED
        assert np.max(np.abs(sol.x - ref.x)) <= 1e-8
    assert len(sizes) > 1
    # a state used for a problem of another size says FAILED and leaves U alone
    qp6, qp_other = big[0][0], next(q for q in small[0] if q.n != big[0][0].n)
    state = solver.state(qp6.n, qp6.m, {})
    U = np.full(qp_other.n + qp_other.m, 7.0)
    status, _ = solve_one(state, _step(qp_other), U)
    assert Status(status) == Status.FAILED
    assert np.all(U == 7.0)
    assert "size" in solver.describe(Status.FAILED, -1, state.info)


def test_warm_state_of_another_h_factorises_the_given_h(solver, random_problems):
    # a state made for H = I, given a QP with another H, must not use I's factor
    qp, ref = random_problems[0][0], random_problems[1][0]
    state = solver.state(qp.n, qp.m, {})
    U = np.zeros(qp.n + qp.m)
    status, _ = solve_one(state, _step(qp), U)
    assert Status(status) == Status.SOLVED
    assert np.max(np.abs(U[: qp.n] - ref.x)) <= 1e-8


def test_takes_no_settings(solver, rmp_problems):
    for preset in ("paper", "high"):
        assert NAME in load_preset(preset).backends
        assert load_preset(preset).settings_for(NAME) == {}
    with pytest.raises(ValueError, match="unknown setting"):
        solve_qp(NAME, rmp_problems[0][0], preset="high", eps_abs=1e-9)
    with pytest.raises(ValueError, match=r"unknown setting.*valid settings: none"):
        solver.state(6, 3, {"eps_abs": 1e-9})


def test_version_mismatch_is_unavailable(monkeypatch):
    monkeypatch.setattr(LIBRARY, "installed_version", lambda: "0.1.9")
    assert "0.1.9" in qc.check_library()
    with pytest.raises(Unavailable, match=r"0\.1\.9"):
        qc.make_solver()
    monkeypatch.setattr(LIBRARY, "installed_version", lambda: None)
    with pytest.raises(Unavailable, match="not installed"):
        qc.make_solver()


@needs_quadprog
def test_wrong_answer_of_the_c_routine_is_unavailable(monkeypatch):
    monkeypatch.setattr(qchecks, "_SANITY_X", qchecks._SANITY_X + 0.5)
    assert "gave code 0" in qc.check_library()
    with pytest.raises(Unavailable, match="qpgen2_"):
        qc.make_solver()


@needs_quadprog
def test_inverse_factor_is_that_of_h():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(5, 5))
    H = A @ A.T + 0.5 * np.eye(5)
    Rinv = inverse_factor(qpgen2_address(), H)
    assert np.array_equal(Rinv, np.triu(Rinv))
    R = np.linalg.inv(Rinv)
    assert np.allclose(R.T @ R, H, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="positive definite"):
        inverse_factor(qpgen2_address(), -np.eye(3))
