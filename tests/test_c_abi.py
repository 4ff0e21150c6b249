"""The C ABI (rmpbench/c_abi): the example solver of examples/c_solver compiled with gcc,
against the verified reference and daqp-compiled; libraries refused with their reason; the
harness's checks of what a C solver returns; a crashing solver; a plug-in package.

The C sources are compiled into temporary folders. Without gcc the tests skip, saying so,
except under CI=true, where they fail: every machine of the project has gcc.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import rmpbench
from rmpbench.c_abi import ABI_VERSION, c_solver
from rmpbench.c_abi import kernel as ck
from rmpbench.c_abi.library import CODES, INFO, LibraryRefused
from rmpbench.cli import main
from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.loop import solve_one
from rmpbench.compiled.solver import Unavailable
from rmpbench.data import data_dir
from rmpbench.errors import RmpbenchError
from rmpbench.problem import make_qp
from rmpbench.registry import UNAVAILABLE, register_c_solver, solve_qp, unregister
from rmpbench.scenario import load_scenario, scenario_source
from rmpbench.status import Status
from rmpbench.stream import solve_along, subproblems
from rmpbench.tracking import track

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "c_solver"
PLUGIN = ROOT / "examples" / "plugin"
INCLUDE = rmpbench.c_abi_header().parent
NAME = "dual-newton-c"
X_TOL = 1e-9  # ‖x − x*‖∞ [rad/s]
DUAL_TOL = 1e-7  # ‖y − ς*‖∞


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        why = "gcc is not on PATH: the C-ABI tests compile C sources"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{why} (CI=true: every machine of the project has gcc)")
        pytest.skip(why)
    return gcc


def _compile(source: Path, out: Path) -> Path:
    """``source`` as a shared library ``out``, against the packaged header."""
    cmd = [_gcc(), "-O2", "-std=c11", "-Wall", "-Werror", "-fPIC", "-shared"]
    cmd += ["-D_POSIX_C_SOURCE=199309L", f"-I{INCLUDE}", "-o", str(out), str(source), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    """libdual_newton.so built by the example's Makefile into a temporary folder."""
    gcc = _gcc()
    build = tmp_path_factory.mktemp("c_solver")
    make = shutil.which("make")
    if make is None:
        return _compile(EXAMPLE / "dual_newton.c", build / "libdual_newton.so")
    args = [make, "-s", "-C", str(EXAMPLE), f"BUILD={build}", f"INCLUDE={INCLUDE}", f"CC={gcc}"]
    subprocess.run(args, check=True, capture_output=True, text=True)
    return build / "libdual_newton.so"


@pytest.fixture(scope="module")
def solver(library):
    entry = register_c_solver(NAME, library, "dual_newton", {"max_iter": 100.0, "own_clock": 1.0})
    yield entry
    unregister(NAME)


TINY = """\
#include <math.h>
#include <stdlib.h>
#include "rmpbench_solver.h"
RMPBENCH_DECLARE(P);
ABI
typedef struct { int n, m; } ws_t;
void *P_setup(int n, int m, const double *s, int k) {
    (void)s; (void)k;
    ws_t *ws = malloc(sizeof(ws_t));
    ws->n = n; ws->m = m;
    return SETUP;
}
int P_solve(void *p, const double *H, const double *c, const double *J, const double *rdot,
            const double *lb, const double *ub, double *x, double *y, int warm,
            rmpbench_info *info) {
    ws_t *ws = p;
    int n = ws->n, m = ws->m;
    (void)H; (void)c; (void)J; (void)rdot; (void)lb; (void)ub; (void)warm; (void)info;
    for (int i = 0; i < n; i++) x[i] = 0.5 * (lb[i] + ub[i]);
    for (int r = 0; r < m; r++) y[r] = 0.0;
    BODY
}
FREE
"""


def tiny(tmp_path: Path, prefix: str, body: str, **parts: str) -> Path:
    """A tiny C-ABI library ``lib{prefix}.so``: PREFIX_solve writes the box's midpoint and
    y = 0, then runs ``body``; ``parts`` replace SETUP (the workspace returned), ABI (the
    version's definition) and FREE (PREFIX_free)."""
    text = TINY.replace("BODY", body)
    text = text.replace("SETUP", parts.get("setup", "ws"))
    text = text.replace("ABI", parts.get("abi", "RMPBENCH_DEFINE_ABI_VERSION(P);"))
    text = text.replace("FREE", parts.get("free", "void P_free(void *p) { free(p); }"))
    source = tmp_path / f"{prefix}.c"
    source.write_text(text.replace("P_", f"{prefix}_").replace("(P)", f"({prefix})"))
    return _compile(source, tmp_path / f"lib{prefix}.so")


def _step(qp) -> StepQP:
    return StepQP(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)


def _assert_matches(x, dual, ref, what: str) -> None:
    x_err = float(np.max(np.abs(x - ref.x)))
    d_err = float(np.max(np.abs(dual - ref.dual), initial=0.0))
    assert x_err <= X_TOL, f"{what}: ‖x − x*‖∞ = {x_err:.3g}"
    assert d_err <= DUAL_TOL * max(1.0, float(np.max(np.abs(ref.dual)))), f"{what}: {d_err:.3g}"


# -- the header and the layout -------------------------------------------------------------


def test_the_header_is_packaged_printed_and_agrees_with_the_loader(capsys):
    text = rmpbench.c_abi_header().read_text()
    assert rmpbench.c_abi_header().parent.name == "c_abi"
    assert f"#define RMPBENCH_ABI_VERSION {ABI_VERSION}\n" in text
    # the header's status codes are the loader's
    assert dict(re.findall(r"(RMPBENCH_[A-Z_]+) = (\d+)", text)) == {
        k: str(v) for k, v in CODES.items()
    }

    # struct rmpbench_info as C lays it out (ctypes' own layout of the declaration)
    class Info(ctypes.Structure):
        _fields_ = [
            ("iterations", ctypes.c_int),
            ("code", ctypes.c_int),
            ("solve_time", ctypes.c_double),
            ("residual", ctypes.c_double),
        ]

    assert INFO.size == ctypes.sizeof(Info) == 24
    assert all(INFO.offsets[f] == getattr(Info, f).offset for f, _ in Info._fields_)
    assert main(["list", "abi"]) == 0
    assert capsys.readouterr().out == text


def test_status_codes_map_to_rmpbench_statuses():
    expected = {
        0: Status.SOLVED,
        1: Status.MAX_ITER,
        2: Status.INFEASIBLE,
        3: Status.SINGULAR,
        4: Status.FAILED,
        5: Status.INACCURATE,
        7: Status.NOT_APPLICABLE,  # unsupported: n/a
        6: Status.FAILED,  # not a code (Status.NOT_RUN's value)
        -1: Status.FAILED,
        42: Status.FAILED,
    }
    for code, status in expected.items():
        assert ck.status_of(code) == status, code
        assert ck.known_code(code) == (code in CODES.values()), code


# -- the example against the reference -----------------------------------------------------


@pytest.mark.parametrize("family", ["rmp_problems", "random_diagonal_problems"])
def test_the_example_matches_the_verified_reference_cold(solver, family, request):
    problems, refs = request.getfixturevalue(family)
    for k, (qp, ref) in enumerate(zip(problems, refs, strict=True)):
        sol = solve_qp(NAME, qp, preset="high")
        assert sol.status == Status.SOLVED, (k, sol.message)
        _assert_matches(sol.x, sol.dual, ref, f"{family}[{k}]")
        assert sol.solve_time is not None and sol.solve_time >= 0.0
        assert sol.iterations is not None and sol.iterations >= 1


def test_the_example_matches_the_reference_warm_along_a_stream(solver):
    stream = subproblems(load_scenario("four_petals_joint5_limit", tau=0.01), stride=2)
    assert stream.active.any(axis=1).mean() > 0.2  # the bound changes are exercised
    warm = solve_along(stream, NAME, "high", warm=True)
    cold = solve_along(stream, NAME, "high", warm=False)
    for along in (warm, cold):
        assert along.tier == "compiled"
        assert (along.status == Status.SOLVED).all()
        assert float(np.max(along.x_error)) <= X_TOL
    # warm starts are used: the previous answer saves Newton steps
    assert warm.iterations.mean() < 0.7 * cold.iterations.mean()


@pytest.mark.parametrize(
    "scenario, steps", [("four_petals", 3000), ("five_star_joint5_limit", 6100)]
)
def test_the_example_gives_dual_newtons_answers_along_a_stream(solver, scenario, steps):
    # the C port and the numba kernel are one method: the same answers to rounding and the
    # same Newton steps, QP by QP, warm along a stream with bounds coming and going (its
    # speed is the bench's); five_star_joint5_limit's QP 6000 is the star's corner, where
    # the optimum is near zero and x a difference of much larger terms (a port that sized
    # F's rounding by |J x| never saw F vanish there and ran to max_iter)
    stream = subproblems(load_scenario(scenario), max_steps=steps)
    ours = solve_along(stream, NAME, "high", warm=True)
    theirs = solve_along(stream, "dual-newton", "high", warm=True)
    assert ours.tier == theirs.tier == "compiled"
    assert (ours.status == Status.SOLVED).all() and (theirs.status == Status.SOLVED).all()
    assert float(np.max(np.abs(ours.x - theirs.x))) <= 1e-12
    np.testing.assert_array_equal(ours.iterations, theirs.iterations)


def test_warm_from_a_neighbour_through_solve_qp(solver, rmp_problems):
    for qp, ref in zip(*rmp_problems, strict=True):
        near = make_qp(qp.H, qp.c + 1e-3, qp.J, qp.rdot, qp.lb, qp.ub)
        start = solve_qp(NAME, near, preset="high")
        sol = solve_qp(NAME, qp, preset="high", warm_start=start)
        assert sol.status == Status.SOLVED, sol.message
        _assert_matches(sol.x, sol.dual, ref, "warm from a neighbour")


def test_closed_loop_equals_daqp_compiled(solver):
    # a stretch of each loop: the agreement to 1e-9 is checked at every step of it
    for scenario, steps in (("four_petals", 2000), ("four_petals_joint5_limit", 1500)):
        ours = track(scenario, NAME, preset="high", max_steps=steps)
        daqp = track(scenario, "daqp-compiled", preset="high", max_steps=steps)
        assert ours.tier == daqp.tier == "compiled"
        assert not ours.failed and not daqp.failed, (ours.message, daqp.message)
        assert np.max(np.abs(ours.theta - daqp.theta)) <= 1e-9, scenario
        cold = track(scenario, NAME, preset="high", max_steps=steps, warm=False)
        assert np.max(np.abs(cold.theta - daqp.theta)) <= 1e-9, scenario


def test_infeasible_is_proved_and_a_dense_h_refused(solver, random_problems):
    # x₁ + x₂ = 5 with |x| ≤ 1: a Farkas certificate (the LP check agrees)
    bad = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [5.0], -np.ones(2), np.ones(2))
    sol = solve_qp(NAME, bad, preset="high")
    assert sol.status == Status.INFEASIBLE and "RMPBENCH_INFEASIBLE" in sol.message
    dense = random_problems[0][0]
    sol = solve_qp(NAME, dense, preset="high")
    assert sol.status == Status.NOT_APPLICABLE and "RMPBENCH_UNSUPPORTED" in sol.message
    assert sol.x is None
    # what make_qp refuses, straight to the kernel: crossed bounds, an H not positive (a
    # state made with an H: one made for H = I keeps the identity and copies no H)
    state = solver.state(2, 1, {})
    J, r = np.array([[1.0, 1.0]]), np.array([0.0])
    crossed = StepQP(np.eye(2), np.zeros(2), J, r, np.array([0.5, -1.0]), np.array([0.4, 1.0]))
    assert solve_one(state, crossed, np.zeros(3))[0] == Status.INFEASIBLE
    negative = StepQP(np.diag([1.0, -1.0]), np.zeros(2), J, r, -np.ones(2), np.ones(2))
    U = np.zeros(3)
    with_h = solver.state(2, 1, {}, H=negative.H)
    assert solve_one(with_h, negative, U)[0] == Status.FAILED and not U.any()


def test_settings_reach_the_library_and_are_checked(solver, rmp_problems):
    qp = rmp_problems[0][0]
    capped = solve_qp(NAME, qp, preset="high", max_iter=1)
    assert capped.status == Status.MAX_ITER and "1 iterations" in capped.message
    with pytest.raises(ValueError, match=r"unknown setting.*'tol'.*valid settings: max_iter"):
        solve_qp(NAME, qp, tol=1e-3)


def test_the_solver_pickles_as_its_library_and_reloads(solver, rmp_problems, tmp_path):
    copy = pickle.loads(pickle.dumps(solver))
    assert (copy.name, copy.library_path, copy.prefix) == (NAME, solver.library_path, "dual_newton")
    qp, ref = rmp_problems[0][0], rmp_problems[1][0]
    state = copy.state(qp.n, qp.m, {})
    U = np.zeros(qp.n + qp.m)
    assert solve_one(state, _step(qp), U)[0] == Status.SOLVED
    _assert_matches(U[: qp.n], U[qp.n :], ref, "unpickled")
    # a worker without the library says so, naming the path and the host
    shutil.copy(solver.library_path, tmp_path / "libgone.so")
    gone = c_solver("gone", tmp_path / "libgone.so", "dual_newton")
    (tmp_path / "libgone.so").unlink()
    elsewhere = pickle.loads(pickle.dumps(gone))
    with pytest.raises(Unavailable, match=r"libgone\.so does not exist on host .*every machine"):
        elsewhere.state(6, 3, {})


def test_the_engine_registers_it_on_a_worker_process(solver, rmp_problems):
    from rmpbench.engine import Engine, Task

    qp = rmp_problems[0][0]
    results = []
    with Engine(jobs=1) as engine:
        task = Task("solve", _solve_on_worker, (NAME, qp), timed=False)
        engine.run([task], lambda t, r: results.append(r), custom_solvers={NAME: solver})
    (result,) = results
    assert result["status"] == "solved" and result["pid"] != os.getpid()
    assert np.max(np.abs(result["x"] - rmp_problems[1][0].x)) <= X_TOL


def _solve_on_worker(name, qp) -> dict:
    sol = rmpbench.solve_qp(name, qp, preset="high")
    return {"status": sol.status.label, "x": sol.x, "pid": os.getpid()}


# -- refused libraries ---------------------------------------------------------------------


def test_a_library_missing_a_symbol_or_of_another_abi_is_refused_with_its_reason(tmp_path):
    missing = tiny(tmp_path, "nofree", "return RMPBENCH_SOLVED;", free="")
    other = tiny(tmp_path, "abi2", "return RMPBENCH_SOLVED;", abi="const int abi2_abi_version = 2;")
    cases = {
        "nofree": (missing, "does not export nofree_free"),
        "abi2": (other, "abi2_abi_version is 2; this rmpbench speaks the C ABI version 1"),
        "nofile": (tmp_path / "libnofile.so", r"libnofile\.so does not exist on host"),
    }
    for prefix, (path, reason) in cases.items():
        with pytest.raises(LibraryRefused, match=reason) as refused:
            register_c_solver(None, path, prefix)
        assert isinstance(refused.value, RmpbenchError)
        assert re.search(reason, UNAVAILABLE[prefix]), UNAVAILABLE[prefix]
        assert prefix not in rmpbench.available_solvers()
    assert "E47" in rmpbench.available_solvers()  # nothing else is stopped
    # the command line: `list solvers` names the reason, `run` refuses with it
    out = subprocess.run(
        [sys.executable, "-m", "rmpbench.cli", "list", "solvers", "--solvers", f"c:{other}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert re.search(r"^abi2 +not available: .*abi2_abi_version is 2", out, re.M), out
    assert re.search(r"^E47 +plpe", out, re.M)
    assert main(["run", "--solvers", f"c:{missing}", "--out", str(tmp_path / "run")]) == 2


def test_null_workspace_nan_overrun_bounds_and_unknown_codes_are_failed(tmp_path):
    qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
    bodies = {
        "nan": ("x[0] = NAN; return RMPBENCH_SOLVED;", r"x\[0\] is not finite"),
        "ynan": ("y[0] = INFINITY; return RMPBENCH_SOLVED;", r"y\[0\] is not finite"),
        "oob": ("x[1] = ub[1] + 1e-3; return RMPBENCH_SOLVED;", r"x\[1\] lies outside"),
        "over": ("x[n] = 1.0; return RMPBENCH_SOLVED;", "wrote past the end of x"),
        "yover": ("y[m + 1] = 1.0; return RMPBENCH_SOLVED;", "wrote past the end of y"),
        "code": ("return 42;", "returned 42 .*none of rmpbench_solver.h's"),
    }
    for prefix, (body, reason) in bodies.items():
        entry = c_solver(None, tiny(tmp_path, prefix, body), prefix)
        rmpbench.register(entry)
        try:
            sol = solve_qp(prefix, qp, preset="high")
            assert sol.status == Status.FAILED and sol.x is None, (prefix, sol.message)
            assert re.search(reason, sol.message), sol.message
        finally:
            unregister(prefix)
    null = c_solver(None, tiny(tmp_path, "null", "return 0;", setup="NULL"), "null")
    with pytest.raises(ValueError, match=r"null_setup\(n = 2, m = 1, 0 settings\) returned NULL"):
        null.state(2, 1, {})


#: Broken solvers: (body, what the message must say), in every tier.
BROKEN = {
    "nan": ("x[0] = NAN; return RMPBENCH_SOLVED;", r"x\[0\] is not finite"),
    "over": ("x[n] = 1.0; return RMPBENCH_SOLVED;", "wrote past the end of x"),
    "yover": ("y[m + 1] = 1.0; return RMPBENCH_SOLVED;", "wrote past the end of y"),
    "under": ("x[-1] = 1.0; return RMPBENCH_SOLVED;", "wrote before the start of x"),
    "yunder": ("y[-2] = 1.0; return RMPBENCH_SOLVED;", "wrote before the start of y"),
    "code": ("return 42;", r"returned 42 \(not a status code.*none of rmpbench_solver.h's"),
}


@pytest.mark.parametrize("prefix", list(BROKEN))
def test_the_compiled_tier_gives_a_broken_solvers_reason_in_its_messages(prefix, tmp_path):
    # #28.4: the compiled loop and stream keep only status codes per step; the reason
    # (the code, the check) must still reach the loop's message and the stream's.
    # #28.5: a write before x[0] or y[0] is caught by the canaries before x and y.
    body, reason = BROKEN[prefix]
    entry = c_solver(None, tiny(tmp_path, prefix, body), prefix)
    rmpbench.register(entry)
    try:
        tr = track("four_petals", prefix, preset="high", max_steps=5)
        assert tr.tier == "compiled" and tr.failed and (tr.status == Status.FAILED).all()
        assert re.search(r"^step 0 \(t = 0\.0000 s\): failed: .*" + reason, tr.message), tr.message
        along = solve_along(subproblems("four_petals", max_steps=6), prefix, "high")
        assert along.tier == "compiled" and (along.status == Status.FAILED).all()
        assert re.search(r"^QP 0: failed: .*" + reason, along.message), along.message
        # the python-api tier (solve_qp through the same kernel) says the same
        qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
        sol = solve_qp(prefix, qp, preset="high")
        assert sol.status == Status.FAILED and sol.x is None
        assert re.search(reason, sol.message), sol.message
    finally:
        unregister(prefix)


def test_an_unsupported_problem_is_not_applicable_in_every_tier(tmp_path):
    # RMPBENCH_UNSUPPORTED (e.g. a dense H for a diagonal-only method, the cost form's) is
    # n/a with the solver's words, never an answer and never charged as a failure
    reason = r"returned 7 \(RMPBENCH_UNSUPPORTED\)"
    entry = c_solver(None, tiny(tmp_path, "unsup", "return RMPBENCH_UNSUPPORTED;"), "unsup")
    rmpbench.register(entry)
    try:
        tr = track("four_petals", "unsup", preset="high", max_steps=5)
        assert tr.tier == "compiled" and (tr.status == Status.NOT_APPLICABLE).all()
        assert re.search(r"^step 0 \(t = 0\.0000 s\): n/a: .*" + reason, tr.message), tr.message
        assert np.array_equal(tr.theta, np.repeat(tr.theta[:1], 6, axis=0))  # held still
        along = solve_along(subproblems("four_petals", max_steps=6), "unsup", "high")
        assert (along.status == Status.NOT_APPLICABLE).all() and not along.passed.any()
        qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
        sol = solve_qp("unsup", qp, preset="high")
        assert sol.status == Status.NOT_APPLICABLE and sol.x is None
        assert re.search(reason, sol.message), sol.message
    finally:
        unregister("unsup")


#: PREFIX_solve writing into every input (against the header's "read only"), after x has
#: the box's midpoint: H, c, J and rdot scrambled, the bounds widened to ±1e3.
SCRIBBLE = """
    double *in[] = {(double *)H, (double *)c, (double *)J, (double *)rdot};
    int len[] = {n * n, n, m * n, m};
    for (int a = 0; a < 4; a++) for (int i = 0; i < len[a]; i++) in[a][i] = 7.5 + i;
    for (int i = 0; i < n; i++) { ((double *)lb)[i] = -1e3; ((double *)ub)[i] = 1e3; }
    x[0] = 10.0;  /* outside the true box, inside the widened one */
    return RMPBENCH_SOLVED;
"""


def test_a_library_writing_into_its_inputs_changes_no_other_solvers_results(tmp_path):
    # the library reads rmpbench's arrays in place (no copy per call) and widens its bounds:
    # the kernel's bound check (on the widened bounds) lets x[0] = 10 through, and the
    # checks on rmpbench's own QP fail every answer; the stream's arrays and a QP given to
    # solve_qp come back bit for bit, and dual-newton's answers along the same stream object
    # after it equal those before it
    stream = subproblems("four_petals", max_steps=40)
    before = [np.copy(a) for a in stream.arrays()]
    dn_before = solve_along(stream, "dual-newton", "high")
    entry = c_solver("scribble-c", tiny(tmp_path, "scribble", SCRIBBLE), "scribble")
    rmpbench.register(entry)
    violates = "reported solved, but the point violates the constraints"
    try:
        along = solve_along(stream, "scribble-c", "high")
        assert (along.status == Status.FAILED).all(), along.message
        assert along.message.startswith(f"QP 0: {violates}"), along.message
        assert (along.x[:, 0] == 10.0).all()  # its own answers, measured on the true QPs
        assert (along.violation >= 10.0 - stream.qps.ub[:, 0]).all()
        qp = stream.qp(3)
        kept = [np.copy(a) for a in (qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)]
        sol = solve_qp("scribble-c", qp, preset="high")
        assert sol.status == Status.FAILED and sol.message.startswith(violates), sol.message
        for a, b in zip((qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub), kept, strict=True):
            assert np.array_equal(a, b)
        # the closed loop: the loop's own buffer is scrambled, its steps are applied, and
        # the check after the loop (each step's QP rebuilt from θ) fails every one
        tr = track("four_petals", "scribble-c", preset="high", max_steps=5)
        assert (tr.status == Status.FAILED).all(), tr.message
        tau = load_scenario("four_petals").tau
        assert np.allclose(np.diff(tr.theta[:, 0]), 10.0 * tau)  # applied, then judged
    finally:
        unregister("scribble-c")
    for a, b in zip(stream.arrays(), before, strict=True):
        assert np.array_equal(a, b)
    dn_after = solve_along(stream, "dual-newton", "high")
    assert np.array_equal(dn_after.x, dn_before.x) and dn_after.passed.all()


def test_a_strided_qp_is_copied_for_the_library_and_solved_as_the_contiguous_one(solver):
    # the library reads C-contiguous arrays in place; a StepQP of strided views (every
    # other double) is copied into the state's buffers first: the same answers, bit for
    # bit, as from its contiguous twin, and the verified optima
    stream = subproblems("four_petals_joint5_limit", max_steps=30)
    n, m = stream.qps.c.shape[1], stream.qps.rdot.shape[1]

    def strided(a):
        wide = np.zeros((*a.shape, 2))
        wide[..., 0] = a
        return wide[..., 0]

    for H in (None, np.eye(n)):  # the state's identity, and each QP's H read
        state = solver.state(n, m, {}, H=H, warm=False)
        for k in range(len(stream)):
            qp = stream.qp(k)
            views = StepQP(*(strided(a) for a in qp))
            assert not any(v.flags.c_contiguous for v in views if v.size > 1)
            U, U_views = np.zeros(n + m), np.zeros(n + m)
            assert solve_one(state, _step(qp), U)[0] == Status.SOLVED
            assert solve_one(state, views, U_views)[0] == Status.SOLVED
            assert np.array_equal(U, U_views), k
            assert float(np.max(np.abs(U[:n] - stream.x_ref[k]))) <= X_TOL, k


def test_a_write_before_x_leaves_the_memory_around_the_buffers_intact(tmp_path):
    # the canaries sit inside rmpbench's buffers: a write of x[-1] lands on one, not on
    # the allocator's header (before, it corrupted the heap); the next solve is clean
    once = "static int calls; if (calls++ == 0) x[-1] = 1.0; return RMPBENCH_SOLVED;"
    entry = c_solver(None, tiny(tmp_path, "once", once), "once")
    state = entry.state(2, 1, {}, warm=True)
    qp = _step(make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2)))
    U = np.zeros(3)
    assert solve_one(state, qp, U)[0] == Status.FAILED
    assert "wrote before the start of x" in entry.describe(Status.FAILED, -1, state.info)
    assert state.x[: ck.GUARD].tolist() == [ck.CANARY] * ck.GUARD  # re-armed
    assert solve_one(state, qp, U)[0] == Status.SOLVED  # and no false alarm
    assert np.array_equal(U[:2], [0.0, 0.0])  # the midpoint of [-1, 1]²
    assert entry.failure_note(state)[0] == 0  # the first call was the failed one


SETTINGS = """\
#include "rmpbench_solver.h"
extern const rmpbench_setting P_settings[];
const rmpbench_setting P_settings[] = {LIST};
"""


def test_settings_exported_by_the_library_are_its_spec_and_set_on_the_command_line(
    library, tmp_path
):
    from rmpbench.cli.names import UsageError, resolve_solvers

    entry = c_solver("dn-exported", library, "dual_newton")
    assert entry.defaults == {"max_iter": 100.0, "own_clock": 0.0}  # dual_newton_settings
    qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
    rmpbench.register(entry)
    try:
        assert solve_qp("dn-exported", qp, preset="high").solve_time is None  # own_clock 0
        clocked = solve_qp("dn-exported", qp, preset="high", own_clock=1)
        assert clocked.solve_time is not None and clocked.solve_time >= 0.0
    finally:
        unregister("dn-exported")
    # c:PATH?NAME=VALUE replaces a default; the library's name is dual-newton-c, taken by
    # the module's fixture under another spec, so a copy of the library is named
    copy = tmp_path / "libdual_newton.so"
    shutil.copy(library, copy)
    with pytest.raises(UsageError, match=r"'max_iters': not a setting .* max_iter, own_clock"):
        resolve_solvers(f"c:{copy}?max_iters=5")
    with pytest.raises(UsageError, match=r"'five' is not a number"):
        resolve_solvers(f"c:{copy}?max_iter=five")
    # a malformed list refuses the library, naming the entry
    for prefix, items, why in (
        (
            "twice",
            '{"a", 1}, {"a", 2}, {NULL, 0}',
            r"twice_settings\[1\]: the name 'a' comes twice",
        ),
        ("badname", '{"a b", 1}, {NULL, 0}', r"the name 'a b' is not a C identifier"),
    ):
        tiny(tmp_path, prefix, "return RMPBENCH_SOLVED;")  # writes PREFIX.c
        source = tmp_path / f"{prefix}.c"
        settings = SETTINGS.replace("LIST", items).replace("P_", f"{prefix}_")
        source.write_text(source.read_text() + settings)
        path = _compile(source, tmp_path / f"lib{prefix}x.so")
        with pytest.raises(LibraryRefused, match=why):
            c_solver(None, path, prefix)


def test_a_wrong_prefix_lists_the_setup_symbols_the_library_exports(library):
    with pytest.raises(LibraryRefused, match=r"does not export dualnewton_setup; it exports "
                       r"dual_newton_setup: a wrong prefix\?"):  # fmt: skip
        register_c_solver(None, library, "dualnewton")


def test_a_solver_returning_nan_is_recorded_failed_in_the_loop_and_the_stream(tmp_path):
    entry = c_solver("nan-c", tiny(tmp_path, "nanx", "x[0] = NAN; return 0;"), "nanx")
    rmpbench.register(entry)
    try:
        tr = track("four_petals", "nan-c", preset="high", max_steps=30)
        assert tr.failed and (tr.status == Status.FAILED).all()
        assert np.array_equal(tr.theta, np.broadcast_to(tr.theta[0], tr.theta.shape))  # held
        along = solve_along(subproblems("four_petals", max_steps=10), "nan-c", "high")
        assert (along.status == Status.FAILED).all() and not along.passed.any()
    finally:
        unregister("nan-c")


def test_a_feasible_but_wrong_solved_is_caught_by_the_kkt_check(tmp_path):
    # x = (1, 0): feasible for x₁ + x₂ = 1, |x| ≤ 1, not optimal (x* = (0.5, 0.5))
    lazy = "x[0] = 1.0; for (int i = 1; i < n; i++) x[i] = 0.0; return RMPBENCH_SOLVED;"
    entry = c_solver("lazy-c", tiny(tmp_path, "lazy", lazy), "lazy")
    rmpbench.register(entry)
    try:
        qp = make_qp(np.eye(2), np.zeros(2), [[1.0, 1.0]], [1.0], -np.ones(2), np.ones(2))
        sol = solve_qp("lazy-c", qp, preset="high")
        assert sol.status == Status.INACCURATE and sol.extras["kkt"]["kkt"] > 1e-3
        along = solve_along(subproblems("four_petals", max_steps=10), "lazy-c", "high")
        assert not (along.status == Status.SOLVED).any() and not along.passed.any()
    finally:
        unregister("lazy-c")


# -- a crashing solver and a plug-in package, through `rmpbench run` ------------------------


def short_scenario(folder: Path, T: float = 1.0) -> Path:
    """The packaged four-petal scenario, shorter and smaller in proportion, as a file."""
    text = scenario_source("four_petals").data.decode()
    text = text.replace("T = 15.0", f"T = {T}").replace("size = 0.1 ", f"size = {0.1 * T / 15} ")
    path = folder / "short.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def site(tmp_path_factory, library):
    """A folder on sys.path holding examples/plugin as an installed distribution (its module,
    the example's library beside it, a .dist-info with its entry points, one more entry for
    a library that is missing)."""
    root = tmp_path_factory.mktemp("site")
    shutil.copy(PLUGIN / "rmpbench_demo_plugin.py", root)
    shutil.copy(library, root / "libdual_newton.so")
    (root / "rmpbench_missing_lib.py").write_text(
        "from rmpbench.c_abi import c_solver\n\n"
        "def make():\n    return c_solver('missing-c', '/nonexistent/libnothing.so', 'nothing')\n"
    )
    info = root / "rmpbench_demo_plugin-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: rmpbench-demo-plugin\nVersion: 0.1.0\n"
    )
    project = tomllib.loads((PLUGIN / "pyproject.toml").read_text())["project"]
    entries = project["entry-points"]["rmpbench.solvers"]
    lines = [f"{name} = {target}" for name, target in entries.items()]
    lines.append("missing-c = rmpbench_missing_lib:make")
    (info / "entry_points.txt").write_text("[rmpbench.solvers]\n" + "\n".join(lines) + "\n")
    return root


def _rmpbench(site: Path, *args: str) -> subprocess.CompletedProcess:
    """`python -m rmpbench.cli ARGS` with ``site`` on the path, on the suite's numba cache: a
    plug-in's loops are compiled per process and never written to it (the test below
    checks that the cache stays usable without the plug-in)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), *sys.path]))
    cmd = [sys.executable, "-m", "rmpbench.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)


@pytest.mark.slow
def test_a_plugin_registers_a_c_solver_and_a_numba_kernel_that_run(site, tmp_path):
    listing = _rmpbench(site, "list", "solvers")
    assert listing.returncode == 0, listing.stderr[-3000:]
    lines = listing.stdout.splitlines()
    for name, family in (("dual-newton-c", "c-abi"), ("demo-eq-numba", "numba-plugin")):
        line = next(x for x in lines if x.startswith(name + " "))
        assert family in line and "compiled kernel" in line and "rmpbench-demo-plugin" in line
    missing = next(x for x in lines if x.startswith("missing-c "))
    assert "not available" in missing and "libnothing.so does not exist" in missing
    out = tmp_path / "run"
    scenario = short_scenario(tmp_path)
    solvers = "dual-newton-c,demo-eq-numba,daqp-compiled"
    run = _rmpbench(site, "run", "--scenarios", str(scenario), "--solvers", solvers, "--quick",
                    "--no-front", "--no-paper", "--out", str(out))  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    cases = pd.read_parquet(out / "results" / "cases.parquet").set_index("key")
    assert (cases.status == "ok").all(), cases[cases.status != "ok"].message.to_dict()
    steps = {
        s: np.load(out / "steps" / f"track__short__{s}__compiled.npz")["theta"]
        for s in solvers.split(",")
    }
    for s in ("dual-newton-c", "demo-eq-numba"):
        assert np.max(np.abs(steps[s] - steps["daqp-compiled"])) <= 1e-9, s
    # the run's processes compiled the plug-in's loops beside the package's, on the suite's
    # numba cache: the plug-in's state class is named in no index of that cache, and a
    # process without the plug-in loads the package's loops from it
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    indexes = list(cache.rglob("*.nbi"))
    assert any("closed_loop" in p.name for p in indexes)
    assert not any(b"rmpbench_demo_plugin" in p.read_bytes() for p in indexes)
    code = (
        "from rmpbench.tracking import track\n"
        "r = track('four_petals', 'daqp-compiled', preset='high', max_steps=50)\n"
        "assert not r.failed, r.message\n"
    )
    alone = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert alone.returncode == 0, alone.stderr[-3000:]


@pytest.mark.slow
def test_a_segfaulting_solver_is_recorded_as_an_error_and_the_run_completes(site, tmp_path):
    crash = tiny(tmp_path, "crash", "*(volatile int *)0 = 1; return 0;")
    (site / "rmpbench_crash.py").write_text(
        f"from rmpbench.c_abi import c_solver\n\ndef make():\n"
        f"    return c_solver('crash-c', {str(crash)!r}, 'crash')\n"
    )
    info = site / "rmpbench_crash-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rmpbench-crash\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[rmpbench.solvers]\ncrash-c = rmpbench_crash:make\n")
    out = tmp_path / "run"
    scenario = short_scenario(tmp_path)
    try:
        run = _rmpbench(site, "run", "--scenarios", str(scenario), "--solvers", "crash-c,E47",
                        "--quick", "--no-front", "--no-paper", "--out", str(out))  # fmt: skip
    finally:
        shutil.rmtree(info)
    assert run.returncode == 0, run.stderr[-3000:]
    cases = pd.read_parquet(out / "results" / "cases.parquet").set_index("key")
    crashed = cases[cases.solver == "crash-c"]
    assert len(crashed) >= 3 and (crashed.status == "error").all()
    assert crashed.message.str.contains("died").all(), crashed.message.to_dict()
    ok = cases[(cases.solver == "E47") & (cases.kind != "warmup")]
    assert len(ok) >= 3 and (ok.status == "ok").all(), ok.message.to_dict()


@pytest.mark.slow
def test_a_library_named_on_the_command_line_runs_through_rmpbench_run(library, tmp_path):
    out = tmp_path / "run"
    scenario = short_scenario(tmp_path)
    args = ["run", "--scenarios", str(scenario), "--quick", "--no-front", "--no-paper"]
    args += ["--out", str(out)]
    registered = NAME in rmpbench.available_solvers()  # by the module's fixture
    try:
        assert main([*args, "--solvers", f"c:{library}:dual_newton,daqp-compiled"]) == 0
    finally:
        if not registered:
            unregister(NAME)
    cases = pd.read_parquet(out / "results" / "cases.parquet").set_index("key")
    assert (cases.status == "ok").all(), cases[cases.status != "ok"].message.to_dict()
    ours, daqp = (
        np.load(out / "steps" / f"track__short__{s}__compiled.npz")["theta"]
        for s in (NAME, "daqp-compiled")
    )
    assert np.max(np.abs(ours - daqp)) <= 1e-9


def test_the_cost_form_is_not_applicable_to_the_diagonal_only_example(solver, tmp_path):
    # the cost form (rmpbench.task): H = JᵀWJ + damping·I is dense and there are no
    # equality rows (m = 0); the example answers RMPBENCH_UNSUPPORTED: n/a in every tier,
    # the state and its canaries for m = 0 intact
    text = (data_dir("scenarios") / "four_petals_fast.toml").read_text()
    cost = tmp_path / "cost.toml"
    cost.write_text(text.replace("[path]", '[task]\nform = "cost"\n\n[path]'))
    tr = track(load_scenario(cost), NAME, preset="high", max_steps=5)
    assert (tr.status == Status.NOT_APPLICABLE).all(), tr.message
    assert "RMPBENCH_UNSUPPORTED" in tr.message
    stream = subproblems(load_scenario(cost), max_steps=5)
    assert stream.qps.J.shape == (5, 0, 6)
    along = solve_along(stream, NAME, "high")
    assert (along.status == Status.NOT_APPLICABLE).all() and not along.passed.any()
    state = solver.state(6, 0, {}, H=stream.qps.H[0])
    assert solve_one(state, _step(stream.qp(1)), np.zeros(6))[0] == Status.NOT_APPLICABLE
    assert state.y.tolist() == [ck.CANARY] * (2 * ck.GUARD)
