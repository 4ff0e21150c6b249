"""daqp-compiled: DAQP's C solver called from compiled code, against independent values.

The answers are checked against the KKT-verified reference optimum (rmpbench.reference), the
struct layouts against ctypes' own layout of the C declarations, and the closed loop against
DAQP through qpsolvers. A missing or mismatched library is skipped with its reason, not an
error.
"""

from __future__ import annotations

import ctypes
import gc
from collections import defaultdict

import numpy as np
import pytest

import rmpbench
from rmpbench.backends import daqp_compiled as dc
from rmpbench.backends.daqp_compiled import layout as dl
from rmpbench.backends.daqp_compiled.kernel import exit_status
from rmpbench.backends.daqp_compiled.library import LIBRARY
from rmpbench.backends.daqp_compiled.state import live_workspaces, make_state

REASON = dc.check_library()
if REASON is not None:
    pytest.skip(f"daqp-compiled unavailable: {REASON}", allow_module_level=True)

# imported after the skip: only needed when the adapter can run
from rmpbench.compiled.bundles import StepQP  # noqa: E402
from rmpbench.compiled.loop import solve_one, solve_sequence  # noqa: E402
from rmpbench.compiled.solver import Unavailable  # noqa: E402
from rmpbench.registry import solve_qp, unregister  # noqa: E402
from rmpbench.scenario import load_scenario  # noqa: E402
from rmpbench.status import Status  # noqa: E402
from rmpbench.tracking import track  # noqa: E402

NAME = "daqp-compiled"
X_TOL = 1e-8
DUAL_TOL = 1e-6


@pytest.fixture(scope="module", autouse=True)
def registered():
    """This module's own registration of daqp-compiled; the registry's entry is put back."""
    # (asking for the names fills the registry: an entry made then is put back afterwards)
    previous = rmpbench.get_solver(NAME) if NAME in rmpbench.available_solvers() else None
    rmpbench.register(dc.make_solver(), replace=True)
    yield
    unregister(NAME)
    if previous is not None:
        rmpbench.register(previous)


def _step(qp) -> StepQP:
    return StepQP(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)


def _stack(problems):
    return (
        np.stack([qp.H for qp in problems]),
        np.stack([qp.c for qp in problems]),
        np.stack([qp.J for qp in problems]),
        np.stack([qp.rdot for qp in problems]),
        np.stack([qp.lb for qp in problems]),
        np.stack([qp.ub for qp in problems]),
    )


def _sequence(problems, *, warm: bool):
    """Answers U (K, n+m) and statuses of the problems (one size) solved in order through
    one state (warm: the working set kept; else reset), and the state."""
    qp0 = problems[0]
    n, m = qp0.n, qp0.m
    identity = all(np.array_equal(qp.H, np.eye(n)) for qp in problems)
    state = make_state(n, m, {}, H=None if identity else qp0.H, warm=warm)
    K = len(problems)
    U = np.zeros((K, n + m))
    status = np.zeros(K, dtype=np.int64)
    iterations = np.zeros(K, dtype=np.int64)
    step_ns = np.full(K, -1, dtype=np.int64)
    internal = np.zeros(K)
    solve_sequence(state, *_stack(problems), U, status, iterations, step_ns, internal, warm, 0)
    return U, status, iterations


# -- the library and its layouts ---------------------------------------------------------


class _Problem(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
    ]


class _Result(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_void_p),
        ("lam", ctypes.c_void_p),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", ctypes.c_int),
        ("iter", ctypes.c_int),
        ("nodes", ctypes.c_int),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
    ]


_D, _I, _P = ctypes.c_double, ctypes.c_int, ctypes.c_void_p
_SETTINGS_FIELDS = [
    ("primal_tol", _D),
    ("dual_tol", _D),
    ("zero_tol", _D),
    ("pivot_tol", _D),
    ("progress_tol", _D),
    ("cycle_tol", _I),
    ("iter_limit", _I),
    ("fval_bound", _D),
    ("eps_prox", _D),
    ("eta_prox", _D),
    ("rho_soft", _D),
    ("rel_subopt", _D),
    ("abs_subopt", _D),
    ("sing_tol", _D),
    ("refactor_tol", _D),
    ("time_limit", _D),
    ("w_soft", _D),
    ("eq_reduction", _I),
    ("presolve", _I),
]


class _Settings(ctypes.Structure):
    _fields_ = _SETTINGS_FIELDS


# DAQPWorkspace of types.h (daqp 0.11.0), field by field
_WORKSPACE_FIELDS = [
    ("qp", _P),
    ("n", _I),
    ("m", _I),
    ("ms", _I),
    *((name, _P) for name in ("M", "dupper", "dlower", "Rinv", "v", "sense", "scaling")),
    *((name, _P) for name in ("RinvD", "x", "xold", "lam", "lam_star", "u")),
    ("fval", _D),
    *((name, _P) for name in ("L", "D", "xldl", "zldl")),
    ("reuse_ind", _I),
    ("WS", _P),
    ("n_active", _I),
    ("iterations", _I),
    ("sing_ind", _I),
    ("prox_mask", _P),
    ("n_prox", _I),
    ("soft_slack", _D),
    ("settings", _P),
    ("bnb", _P),
    ("outer_iter", _I),
    *((name, _P) for name in ("hierarchy", "avi", "eq", "timer", "Mu")),
    *((name, _P) for name in ("rho_ls", "rho_us", "w_ls", "w_us")),
    ("state", _I),
]


class _Workspace(ctypes.Structure):
    _fields_ = _WORKSPACE_FIELDS


def test_pinned_offsets_are_the_c_layout_of_the_declarations():
    for struct, pinned in (
        (_Problem, dl.PROBLEM),
        (_Result, dl.RESULT),
        (_Workspace, dl.WORKSPACE),
    ):
        assert ctypes.sizeof(struct) == pinned.size == dl.PINNED_SIZES[pinned.name], struct
        for name, offset in pinned.offsets.items():
            assert getattr(struct, name).offset == offset, f"{struct.__name__}.{name}"
    assert ctypes.sizeof(_Settings) == dl.SETTINGS.size == dl.PINNED_SIZES["DAQPSettings"]
    assert [name for name, _ in _SETTINGS_FIELDS] == list(dl.SETTINGS.offsets)
    for name, offset in dl.SETTINGS.offsets.items():
        assert getattr(_Settings, name).offset == offset, name
        kind = dl.SETTINGS.kinds[name]
        assert kind == ("double" if dict(_SETTINGS_FIELDS)[name] is _D else "int"), name


def test_library_check_passes_and_the_solver_registers():
    assert dc.check_library() is None
    entry = rmpbench.get_solver(NAME)
    assert entry.family == "c-library" and entry.has_kernel
    assert "0.11.0" in dl.SUPPORTED_VERSIONS


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        (
            lambda mp: mp.setattr(LIBRARY, "installed_version", lambda: "0.10.3"),
            r"daqp 0\.10\.3 is installed.*pinned to 0\.11\.0",
        ),
        (
            lambda mp: mp.setattr(LIBRARY, "installed_version", lambda: None),
            "daqp is not installed",
        ),
        (
            lambda mp: mp.setattr(LIBRARY, "symbols", (*LIBRARY.symbols, "daqp_no_such_function")),
            "does not export daqp_no_such",
        ),
        (
            lambda mp: mp.setitem(dl.DEFAULT_SETTINGS, "iter_limit", 123),
            r"DAQPSettings\.iter_limit at offset 44 reads 10000, expected the default 123",
        ),
        (
            lambda mp: mp.setitem(dl.PINNED_SIZES, "DAQPResult", 72),
            "DAQPResult has 64 bytes, pinned 72",
        ),
    ],
    ids=["version", "missing", "symbol", "settings", "size"],
)
def test_a_mismatch_is_unavailable_with_its_reason(monkeypatch, patch, message):
    patch(monkeypatch)
    assert dc.check_library() is not None
    with pytest.raises(Unavailable, match=message):
        dc.make_solver()


def test_settings_reach_daqp_and_are_checked():
    state = make_state(3, 1, {"primal_tol": 1e-9, "iter_limit": 77, "eps_prox": 0.0})
    assert dl.SETTINGS.read(state.settings_buf, "primal_tol") == 1e-9
    assert dl.SETTINGS.read(state.settings_buf, "iter_limit") == 77
    assert dl.SETTINGS.read(state.settings_buf, "eps_prox") == 0.0
    assert dl.SETTINGS.read(state.settings_buf, "dual_tol") == dl.DEFAULT_SETTINGS["dual_tol"]
    qp = rmpbench.make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match=r"unknown setting.*'tol'"):
        solve_qp(NAME, qp, tol=1e-3)
    with pytest.raises(ValueError, match="'iter_limit' must be ≥ 1"):
        solve_qp(NAME, qp, iter_limit=0)


# -- answers against the verified reference ---------------------------------------------


@pytest.mark.parametrize("family", ["rmp_problems", "random_problems"])
def test_solve_qp_matches_the_reference(family, request):
    problems, refs = request.getfixturevalue(family)
    for k, (qp, ref) in enumerate(zip(problems, refs, strict=True)):
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED, f"{k}: {sol.message}"
        assert np.max(np.abs(sol.x - ref.x)) <= X_TOL, k
        assert np.max(np.abs(sol.dual - ref.dual)) <= DUAL_TOL, k
        assert sol.iterations is not None and sol.iterations >= 1
        assert sol.solve_time is not None and sol.solve_time > 0.0  # DAQP's own clock
        assert "daqp exit flag 1" in sol.message


@pytest.mark.parametrize("family", ["rmp_problems", "random_problems"])
def test_cold_and_warm_sequences_match_the_reference_and_each_other(family, request):
    problems, refs = request.getfixturevalue(family)
    groups = defaultdict(list)  # problems of one size, in order
    for k, qp in enumerate(problems):
        groups[(qp.n, qp.m)].append(k)
    for idx in groups.values():
        group = [problems[k] for k in idx]
        U_cold, st_cold, _ = _sequence(group, warm=False)
        U_warm, st_warm, _ = _sequence(group, warm=True)
        assert np.all(st_cold == Status.SOLVED) and np.all(st_warm == Status.SOLVED)
        for j, k in enumerate(idx):
            n = problems[k].n
            for U in (U_cold[j], U_warm[j]):
                assert np.max(np.abs(U[:n] - refs[k].x)) <= X_TOL, k
                assert np.max(np.abs(U[n:] - refs[k].dual)) <= DUAL_TOL, k
        assert np.max(np.abs(U_cold[:, :n] - U_warm[:, :n])) <= 1e-9


def test_warm_keeps_the_working_set_and_cold_resets_it(rmp_problems):
    problems, refs = rmp_problems
    for k in range(1, len(problems)):
        qp, previous = problems[k], problems[k - 1]
        warm = make_state(qp.n, qp.m, {}, warm=True)
        cold = make_state(qp.n, qp.m, {}, warm=False)
        counts = {}
        for label, state in (("warm", warm), ("cold", cold)):
            U = np.zeros(qp.n + qp.m)
            assert solve_one(state, _step(previous), U)[0] == Status.SOLVED
            first = solve_one(state, _step(qp), U)  # from the neighbour's working set
            again = solve_one(state, _step(qp), U)  # from its own optimal working set
            assert first[0] == again[0] == Status.SOLVED
            assert np.max(np.abs(U[: qp.n] - refs[k].x)) <= X_TOL
            assert np.max(np.abs(U[qp.n :] - refs[k].dual)) <= DUAL_TOL
            counts[label] = (int(first[1]), int(again[1]))
        assert counts["warm"][1] == 1, counts  # the optimal working set: one iteration
        assert counts["cold"][0] == counts["cold"][1], counts  # cold: the same either way


def test_warm_start_from_a_neighbour_through_solve_qp(rmp_problems):
    problems, refs = rmp_problems
    for k in range(1, len(problems)):
        previous = solve_qp(NAME, problems[k - 1], preset="high")
        sol = solve_qp(NAME, problems[k], preset="high", warm_start=previous)
        assert sol.status == Status.SOLVED
        assert np.max(np.abs(sol.x - refs[k].x)) <= X_TOL
        assert np.max(np.abs(sol.dual - refs[k].dual)) <= DUAL_TOL


# -- failures as statuses ------------------------------------------------------------------

_INFEASIBLE = (np.eye(2), np.zeros(2), [[1.0, 1.0]], [5.0], -np.ones(2), np.ones(2))


def test_infeasible_is_infeasible_never_solved():
    sol = rmpbench.solve(NAME, *_INFEASIBLE, preset="high")
    assert sol.status == Status.INFEASIBLE
    assert "exit flag -1" in sol.message
    step = StepQP(*(np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in _INFEASIBLE))
    for warm in (True, False):
        state = make_state(2, 1, {}, warm=warm)
        U = np.full(3, 7.0)
        status, _ = solve_one(state, step, U)
        assert status == Status.INFEASIBLE
        assert np.array_equal(U, np.full(3, 7.0))  # no answer: U left as it was
        # the workspace recovers: a feasible problem next is solved
        feasible = step._replace(rdot=np.array([1.0]))
        assert solve_one(state, feasible, U)[0] == Status.SOLVED
        assert np.allclose(U, [0.5, 0.5, 0.5], atol=1e-12)  # Hx + c = Jᵀς: ς = 0.5


def test_crossed_bounds_are_infeasible_at_the_update():
    # lb > ub (past make_qp's validation): DAQP's update rejects it before any solve
    step = StepQP(
        np.eye(2), np.zeros(2), np.array([[1.0, 1.0]]), np.array([0.0]), np.ones(2), -np.ones(2)
    )
    state = make_state(2, 1, {})
    status, iterations = solve_one(state, step, np.zeros(3))
    assert status == Status.INFEASIBLE and iterations == 0
    assert state.info[dl.INFO_EXITFLAG] == dl.EXIT_INFEASIBLE


def test_iteration_limit_is_max_iter_never_solved(rmp_problems):
    problems, _ = rmp_problems
    qp = next(q for q in problems if solve_qp(NAME, q, preset="high").iterations >= 3)
    sol = solve_qp(NAME, qp, preset="high", iter_limit=1)
    # a fresh state per settings: the first iteration cannot reach the optimum
    assert sol.status == Status.MAX_ITER
    assert "exit flag -4" in sol.message


def test_every_exit_flag_maps_to_a_status_and_only_optimal_is_solved():
    solved = [flag for flag in dl.EXIT_NAMES if exit_status(flag) == Status.SOLVED]
    assert solved == [dl.EXIT_OPTIMAL]
    assert exit_status(dl.EXIT_INFEASIBLE) == Status.INFEASIBLE
    assert exit_status(dl.EXIT_ITERLIMIT) == Status.MAX_ITER
    assert exit_status(dl.EXIT_OPTIMAL_INEXACT) == Status.INACCURATE
    for flag in (2, 3, 5, -2, -3, -5, -6, -8, 0, 99):
        assert exit_status(flag) == Status.FAILED, flag


# -- the closed loop and sizes -------------------------------------------------------------


def test_closed_loop_follows_daqp_through_qpsolvers():
    scenario = load_scenario("four_petals", tau=0.01)
    compiled = track(scenario, NAME, preset="high")
    python = track(scenario, "daqp", preset="high")
    assert compiled.tier == "compiled" and python.tier == "python-api"
    assert not compiled.failed and not python.failed, (compiled.message, python.message)
    assert np.max(np.abs(compiled.theta - python.theta)) <= 1e-9
    cold = track(scenario, NAME, preset="high", warm=False)
    assert np.max(np.abs(cold.theta - compiled.theta)) <= 1e-9


def test_a_size_change_between_calls_makes_a_new_state():
    rng = np.random.default_rng(5)
    for n, m in ((6, 3), (4, 2), (6, 3), (4, 2)):
        J = rng.normal(size=(m, n))
        lb, ub = -np.ones(n), np.ones(n)
        rdot = J @ rng.uniform(-0.5, 0.5, n)
        c = rng.normal(size=n)
        sol = rmpbench.solve(NAME, np.eye(n), c, J, rdot, lb, ub, preset="high")
        assert sol.status == Status.SOLVED
        ref = rmpbench.reference(np.eye(n), c, J, rdot, lb, ub)
        assert np.max(np.abs(sol.x - ref.x)) <= X_TOL
        assert np.max(np.abs(sol.dual - ref.dual)) <= DUAL_TOL


def test_states_free_their_workspace_when_collected(monkeypatch):
    """Every collected state's workspace is freed by DAQP itself: free_daqp_workspace sets
    DAQPWorkspace.lam and free_daqp_ldp .sense to NULL, which a finalizer that never runs,
    or frees another struct, leaves set; the count of live workspaces comes back."""
    import rmpbench.backends.daqp_compiled.state as daqp_state

    freed = []
    free = daqp_state.free_workspace

    def spy(lib, work_buf, keep):
        free(lib, work_buf, keep)
        freed.append(work_buf)

    monkeypatch.setattr(daqp_state, "free_workspace", spy)
    gc.collect()
    before = live_workspaces()
    bufs = []
    for _ in range(50):
        state = make_state(7, 3, {}, warm=True)
        status, _ = solve_one(state, _step(rmpbench.make_qp(*_feasible(7, 3))), np.zeros(10))
        assert status == Status.SOLVED
        assert dl.WORKSPACE.read(state.work_buf, "lam") != 0
        assert dl.WORKSPACE.read(state.work_buf, "sense") != 0
        assert live_workspaces() == before + 1 + len(bufs) - len(freed)
        bufs.append(state.work_buf.ctypes.data)
        del state
    gc.collect()
    assert live_workspaces() == before
    assert sorted(buf.ctypes.data for buf in freed) == sorted(bufs)
    for buf in freed:
        assert dl.WORKSPACE.read(buf, "lam") == 0 and dl.WORKSPACE.read(buf, "sense") == 0


def _feasible(n: int, m: int):
    J = np.ones((m, n)) + np.eye(m, n)
    return np.eye(n), np.zeros(n), J, np.full(m, 0.1), -np.ones(n), np.ones(n)
