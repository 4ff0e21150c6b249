"""osqp-compiled: OSQP's C API from compiled code, against the verified references.

Skipped as a whole when the installed OSQP is not the build the struct layouts are pinned
to (the reason is check_library()'s).
"""

from __future__ import annotations

import ctypes
import gc

import numpy as np
import pytest

import rmpbench
from rmpbench.backends import osqp_compiled as oc
from rmpbench.backends.osqp_compiled import layout as ol
from rmpbench.backends.osqp_compiled.kernel import status_of
from rmpbench.backends.osqp_compiled.library import LIBRARY
from rmpbench.backends.osqp_compiled.state import live_workspaces
from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.loop import solve_one, solve_sequence
from rmpbench.compiled.solver import Unavailable
from rmpbench.presets import load_preset
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.registry import solve_qp
from rmpbench.scenario import load_scenario
from rmpbench.status import Status
from rmpbench.tracking import track

REASON = oc.check_library()
pytestmark = pytest.mark.skipif(REASON is not None, reason=str(REASON))

NAME = "osqp-compiled"
X_TOL = 1e-8  # ‖x − x*‖∞ [rad/s]
DUAL_TOL = 1e-6  # ‖ς − ς*‖∞


@pytest.fixture(scope="module", autouse=True)
def registered():
    """This module's own registration of osqp-compiled; whatever was registered under the
    name before is put back afterwards."""
    if REASON is not None:
        yield None
        return
    # (asking for the names fills the registry: an entry made then is put back afterwards)
    previous = rmpbench.get_solver(NAME) if NAME in rmpbench.available_solvers() else None
    solver = oc.make_solver()
    rmpbench.register(solver, replace=True)
    yield solver
    rmpbench.registry.unregister(NAME)
    if previous is not None:
        rmpbench.register(previous)


def high() -> dict:
    return load_preset("high").settings_for(NAME)


def neighbour(qp):
    """The same problem with c moved by 1e-3 of its largest entry: a nearby optimum."""
    return make_qp(qp.H, qp.c + 1e-3 * np.max(np.abs(qp.c)), qp.J, qp.rdot, qp.lb, qp.ub)


def step(qp) -> StepQP:
    """The compiled-tier bundle of a QP."""
    return StepQP(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)


def fresh_solve(qp, U0, *, warm=True, **settings):
    """One solve of qp from U0 in a new state: (status, iterations, U)."""
    H = None if np.array_equal(qp.H, np.eye(qp.n)) else qp.H
    state = rmpbench.registry.get_solver(NAME).state(
        qp.n, qp.m, {**high(), **settings}, H=H, warm=warm
    )
    U = np.array(U0, dtype=np.float64)
    status, iterations = solve_one(state, step(qp), U)
    return Status(status), int(iterations), U


def assert_matches(x, dual, ref, what):
    x_err = float(np.max(np.abs(x - ref.x)))
    d_err = float(np.max(np.abs(dual - ref.dual), initial=0.0))
    assert x_err <= X_TOL, f"{what}: ‖x − x*‖∞ = {x_err:.3g}"
    assert d_err <= DUAL_TOL, f"{what}: ‖ς − ς*‖∞ = {d_err:.3g}"


# -- the library and its layouts -----------------------------------------------------------


def test_layouts_agree_with_ctypes():
    ctype = {
        "int": ctypes.c_int32,
        "enum": ctypes.c_int,
        "double": ctypes.c_double,
        "ptr": ctypes.c_void_p,
        "char32": ctypes.c_char * 32,
    }
    for name, fields in ol.STRUCTS.items():
        struct = type(name, (ctypes.Structure,), {"_fields_": [(f, ctype[k]) for f, k in fields]})
        lay = ol.LAYOUTS[name]
        assert lay.size == ctypes.sizeof(struct) == ol.PINNED_SIZES[name], name
        for field, _ in fields:
            assert lay.offsets[field] == getattr(struct, field).offset, f"{name}.{field}"


def test_pinned_build_is_installed():
    lib = LIBRARY.open()
    assert lib.package_version in ol.SUPPORTED_VERSIONS
    assert lib.c_version == ol.SUPPORTED_VERSIONS[lib.package_version]
    assert set(lib.address) == set(ol.SYMBOLS) and all(lib.address.values())


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        (
            lambda mp: mp.setattr(LIBRARY, "installed_version", lambda: "0.6.7"),
            "osqp 0.6.7 is installed",
        ),
        (
            lambda mp: mp.setitem(ol.SUPPORTED_VERSIONS, "1.1.3", "9.9.9"),
            "carries OSQP C library 1.0.0, expected 9.9.9",
        ),
        (
            lambda mp: mp.setattr(LIBRARY, "symbols", (*LIBRARY.symbols, "osqp_no_such_symbol")),
            "does not export osqp_no_such_symbol",
        ),
        (
            lambda mp: mp.setitem(ol.LAYOUTS["OSQPSettings"].offsets, "eps_abs", 136),
            r"OSQPSettings.eps_abs at offset 136 reads 0.0001, expected the default 0.001",
        ),
        (
            lambda mp: mp.setitem(ol.LAYOUTS["OSQPInfo"].offsets, "prim_res", 40),
            "iter or prim_res do not read back",
        ),
        (
            lambda mp: mp.setitem(ol.LAYOUTS["OSQPSolution"].offsets, "x", 8),
            "OSQPSolution does not fit",
        ),
        (lambda mp: mp.setitem(ol.PINNED_SIZES, "OSQPInfo", 160), "OSQPInfo has 152 bytes"),
    ],
    ids=["package", "c-version", "symbol", "settings", "info", "solution", "size"],
)
def test_a_mismatch_gives_unavailable_with_the_reason(monkeypatch, patch, match):
    patch(monkeypatch)
    assert oc.check_library() is not None
    with pytest.raises(Unavailable, match=match):
        oc.make_solver()


def test_missing_package_gives_unavailable(monkeypatch):
    monkeypatch.setattr(LIBRARY, "installed_version", lambda: None)
    with pytest.raises(Unavailable, match="osqp is not installed"):
        oc.make_solver()


def test_status_mapping_is_explicit():
    expected = {
        1: Status.SOLVED,
        2: Status.INACCURATE,
        3: Status.INFEASIBLE,
        4: Status.INFEASIBLE,
        5: Status.FAILED,  # dual infeasible
        6: Status.FAILED,
        7: Status.MAX_ITER,
        8: Status.MAX_ITER,  # time limit
        9: Status.FAILED,  # non convex
        10: Status.FAILED,  # interrupted
        11: Status.FAILED,  # unsolved
        0: Status.FAILED,
        99: Status.FAILED,
    }
    for value, status in expected.items():
        assert status_of(value) == status, value
    assert set(ol.OSQP_STATUS.values()) == set(range(1, 12))


def test_settings_are_checked():
    with pytest.raises(ValueError, match=r"unknown setting.*'verbose'.*valid settings: adaptive"):
        rmpbench.registry.get_solver(NAME).state(3, 1, {"verbose": True})
    with pytest.raises(ValueError, match="'eps_abs' must be ≥ 0"):
        rmpbench.registry.get_solver(NAME).state(3, 1, {"eps_abs": -1.0})
    # accepted by the spec, refused by OSQP's own validation: a FAILED answer, not a crash
    qp = make_qp(np.eye(2), np.zeros(2), np.ones((1, 2)), [1.0], -np.ones(2), np.ones(2))
    sol = solve_qp(NAME, qp, preset="high", eps_abs=0.0, eps_rel=0.0)
    assert sol.status == Status.FAILED and "osqp_setup failed" in sol.message


# -- against the references ----------------------------------------------------------------


def test_rmp_qps_cold_matches_the_reference(rmp_problems):
    for k, (qp, ref) in enumerate(zip(*rmp_problems, strict=True)):
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED, (k, sol.message)
        assert_matches(sol.x, sol.dual, ref, f"problem {k}")
        assert sol.solve_time is not None and 0.0 < sol.solve_time < 1.0
        assert sol.residual is not None and sol.residual < 1e-8


def stacked(problems):
    """(H, c, J, rdot, lb, ub), each stacked over the problems."""
    fields = ("H", "c", "J", "rdot", "lb", "ub")
    return [np.ascontiguousarray(np.stack([getattr(qp, f) for qp in problems])) for f in fields]


def run_sequence(problems, warm):
    """solve_sequence through one state (warm: each from the previous answer)."""
    n, m = problems[0].n, problems[0].m
    K = len(problems)
    state = rmpbench.registry.get_solver(NAME).state(n, m, high(), warm=warm)
    U = np.zeros((K, n + m))
    status = np.zeros(K, dtype=np.int64)
    iterations = np.zeros(K, dtype=np.int64)
    step_ns = np.full(K, -1, dtype=np.int64)
    internal = np.zeros(len(problems))
    solve_sequence(state, *stacked(problems), U, status, iterations, step_ns, internal, warm, 0)
    return U, status, iterations


def test_rmp_qps_in_sequence_warm_and_cold_match_and_agree(rmp_problems):
    problems, refs = rmp_problems
    n = problems[0].n
    U_warm, st_warm, _ = run_sequence(problems, warm=True)
    U_cold, st_cold, _ = run_sequence(problems, warm=False)
    assert np.all(st_warm == Status.SOLVED) and np.all(st_cold == Status.SOLVED)
    for k, ref in enumerate(refs):
        assert_matches(U_warm[k, :n], U_warm[k, n:], ref, f"warm {k}")
        assert_matches(U_cold[k, :n], U_cold[k, n:], ref, f"cold {k}")
    assert np.max(np.abs(U_warm - U_cold)) <= X_TOL


def test_rmp_qps_warm_from_a_neighbour_needs_fewer_iterations(rmp_problems):
    warm_total = cold_total = 0
    for k, (qp, ref) in enumerate(zip(*rmp_problems, strict=True)):
        near = reference_qp(neighbour(qp))
        st_c, it_c, U_c = fresh_solve(qp, np.zeros(qp.n + qp.m))
        st_w, it_w, U_w = fresh_solve(qp, near.U)
        assert st_c == st_w == Status.SOLVED, k
        assert_matches(U_w[: qp.n], U_w[qp.n :], ref, f"warm {k}")
        assert np.max(np.abs(U_w - U_c)) <= X_TOL
        assert it_w <= it_c, f"problem {k}: warm {it_w} > cold {it_c} iterations"
        warm_total, cold_total = warm_total + it_w, cold_total + it_c
    assert warm_total < 0.8 * cold_total
    # from its own optimum: done at OSQP's first termination check
    qp, ref = rmp_problems[0][0], rmp_problems[1][0]
    st, it, _ = fresh_solve(qp, ref.U)
    assert st == Status.SOLVED and it == high().get("check_termination", 25)
    # a cold state ignores the warm start
    st, it_cold_state, _ = fresh_solve(qp, ref.U, warm=False)
    assert st == Status.SOLVED and it_cold_state > it


def test_random_qps_cold_and_warm_match_the_reference(random_problems):
    unsolved = []
    warm_total = cold_total = 0
    for k, (qp, ref) in enumerate(zip(*random_problems, strict=True)):
        sol = solve_qp(NAME, qp, preset="high")
        if sol.status != Status.SOLVED:
            unsolved.append((k, sol))
            continue
        assert_matches(sol.x, sol.dual, ref, f"cold {k}")
        warm = solve_qp(NAME, qp, preset="high", warm_start=reference_qp(neighbour(qp)).U)
        assert warm.status == Status.SOLVED, (k, warm.message)
        assert_matches(warm.x, warm.dual, ref, f"warm {k}")
        assert np.max(np.abs(warm.x - sol.x)) <= X_TOL
        warm_total, cold_total = warm_total + warm.iterations, cold_total + sol.iterations
    assert warm_total < 0.8 * cold_total
    # one problem (k = 10) stalls in OSQP itself at these settings (osqp-native and
    # qpsolvers' osqp stop there too): never SOLVED, and solved once ρ adapts more often
    assert len(unsolved) <= 1
    for k, sol in unsolved:
        assert sol.status == Status.MAX_ITER, (k, sol.message)
        assert "maximum iterations reached" in sol.message
        again = solve_qp(NAME, random_problems[0][k], preset="high", adaptive_rho_interval=25)
        assert again.status == Status.SOLVED
        assert_matches(again.x, again.dual, random_problems[1][k], f"problem {k}, ρ every 25")


def test_max_iter_is_never_solved(rmp_problems):
    qp = rmp_problems[0][0]
    sol = solve_qp(NAME, qp, preset="high", max_iter=10)
    assert sol.status in (Status.MAX_ITER, Status.INACCURATE)
    assert sol.iterations == 10


@pytest.mark.parametrize("preset", ["paper", "high"])
def test_infeasible_problem_is_infeasible(preset):
    # x1 + x2 = 5 with |x| ≤ 1 has no point
    args = (np.eye(2), np.zeros(2), np.ones((1, 2)), [5.0], -np.ones(2), np.ones(2))
    sol = rmpbench.solve(NAME, *args, preset=preset)
    assert sol.status == Status.INFEASIBLE, sol.message
    assert "primal infeasible" in sol.message
    # through one state: U is left as it was, and the next (feasible) problem solves
    state = rmpbench.registry.get_solver(NAME).state(2, 1, high())
    U = np.array([0.25, -0.5, 0.125])
    status, _ = solve_one(state, step(make_qp(*args)), U)
    assert status == Status.INFEASIBLE
    assert np.array_equal(U, [0.25, -0.5, 0.125])
    ok = make_qp(np.eye(2), np.zeros(2), np.ones((1, 2)), [1.0], -np.ones(2), np.ones(2))
    status, _ = solve_one(state, step(ok), U)
    assert status == Status.SOLVED
    assert np.allclose(U, [0.5, 0.5, 0.5], atol=1e-9)


# -- closed loop, sizes, memory ------------------------------------------------------------


def test_closed_loop_follows_daqp():
    scenario = load_scenario("four_petals", tau=0.01)
    ours = track(scenario, NAME, preset="high")
    daqp = track(scenario, "daqp", preset="high")
    assert ours.tier == "compiled"
    assert not ours.failed, ours.message
    assert np.max(np.abs(ours.theta - daqp.theta)) <= 1e-8
    cold = track(scenario, NAME, preset="high", warm=False)
    assert not cold.failed and np.max(np.abs(cold.theta - daqp.theta)) <= 1e-8


def test_size_change_sets_up_a_new_workspace_and_frees_the_old(rmp_problems, random_problems):
    gc.collect()
    before = live_workspaces()
    sequence = [
        (rmp_problems[0][0], rmp_problems[1][0]),
        *[(qp, ref) for qp, ref in zip(*random_problems, strict=True)][:6],
        (rmp_problems[0][1], rmp_problems[1][1]),
    ]
    sizes = {(qp.n, qp.m) for qp, _ in sequence}
    assert len(sizes) >= 3
    for qp, ref in sequence:
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED, sol.message
        assert_matches(sol.x, sol.dual, ref, f"n = {qp.n}, m = {qp.m}")
    gc.collect()
    # the registry entry keeps a few recent states (CompiledSolver's cache), not one per call
    assert live_workspaces() <= before + 4
    # a state's OSQP workspace is freed with the state
    during = live_workspaces()
    state = rmpbench.registry.get_solver(NAME).state(4, 2, high())
    assert live_workspaces() == during + 1
    del state
    gc.collect()
    assert live_workspaces() == during


def test_a_problem_of_another_size_fails_without_a_crash(rmp_problems, random_problems):
    state = rmpbench.registry.get_solver(NAME).state(6, 3, high())
    small = next(qp for qp in random_problems[0] if (qp.n, qp.m) != (6, 3))
    U = np.zeros(small.n + small.m)
    status, iterations = solve_one(state, step(small), U)
    assert status == Status.FAILED and iterations == -1
    assert np.array_equal(U, np.zeros(small.n + small.m))
    # the state still solves its own size
    qp, ref = rmp_problems[0][0], rmp_problems[1][0]
    U = np.zeros(qp.n + qp.m)
    status, _ = solve_one(state, step(qp), U)
    assert status == Status.SOLVED
    assert_matches(U[: qp.n], U[qp.n :], ref, "after a wrong-size call")
