"""Solver plug-ins: a package registers a solver through the entry-point group
``rmpbench.solvers``, and rmpbench treats it like any other solver."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit

from rmpbench.compiled.kernels import INFO_SIZE, register_kernel
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.registry import register, solve_qp, unregister
from rmpbench.status import Status
from rmpbench.stream import solve_along, subproblems
from rmpbench.words import Family

DEMO = Path(__file__).parent / "plugin_demo"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A folder on sys.path that holds the demo plug-in as an installed distribution: its
    module and a .dist-info with the entry points (what pip would write)."""
    root = tmp_path_factory.mktemp("site")
    (root / "rmpbench_slsqp.py").write_text((DEMO / "rmpbench_slsqp.py").read_text())
    info = root / "rmpbench_slsqp-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rmpbench-slsqp\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[rmpbench.solvers]\n"
        "scipy-slsqp = rmpbench_slsqp:make_solver\n"
        "broken-one = rmpbench_slsqp:broken\n"
    )
    return root


def _python(site: Path, code: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), *sys.path]))
    return subprocess.run(
        [sys.executable, *args] if args else [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )


def test_a_plugin_is_registered_and_solves_like_any_other(site):
    code = """
import json, warnings
import numpy as np
import rmpbench
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    rmpbench.available_solvers()  # the registry fills (and loads the plug-ins) on first use
from rmpbench.sample_problems import rmp_qps
from rmpbench.registry import PLUGINS
errors = []
for qp in rmp_qps(10):
    ref = rmpbench.reference(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)
    sol = rmpbench.solve_qp("scipy-slsqp", qp, preset="high")
    errors.append(float(np.max(np.abs(sol.x - ref.x))) if sol.x is not None else None)
print(json.dumps({"plugins": PLUGINS, "errors": errors,
                  "warnings": [str(w.message) for w in caught],
                  "solvers": rmpbench.available_solvers()}))
"""
    res = _python(site, code)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["plugins"] == {"scipy-slsqp": "rmpbench-slsqp"}
    assert "scipy-slsqp" in out["solvers"]
    # SLSQP, a second solver, lands on the verified optimum of every problem
    assert all(e is not None and e <= 1e-6 for e in out["errors"]), out["errors"]
    # the broken entry point warns with its name, and stops nothing
    assert any("'broken-one'" in w and "not loaded" in w for w in out["warnings"])


@pytest.mark.slow
def test_list_and_run_treat_the_plugin_like_any_other_solver(site, tmp_path):
    listing = _python(site, "", "-m", "rmpbench.cli", "list", "solvers")
    assert listing.returncode == 0, listing.stderr[-2000:]
    line = next(x for x in listing.stdout.splitlines() if x.startswith("scipy-slsqp"))
    assert "plug-in from rmpbench-slsqp" in line
    assert any(
        x.startswith("broken-one") and "not available" in x for x in listing.stdout.splitlines()
    )
    run = _python(
        site,
        "",
        "-m",
        "rmpbench.cli",
        "run",
        "--scenarios",
        "four_petals",
        "--solvers",
        "scipy-slsqp",
        "--quick",
        "--no-front",
        "--no-paper",
        "--out",
        str(tmp_path / "run"),
    )
    assert run.returncode == 0, run.stderr[-3000:]
    xval = (tmp_path / "run" / "results" / "xval.csv").read_text()
    assert "scipy-slsqp" in xval


class ScribbleState(NamedTuple):
    """A numba plug-in's state that holds nothing but its info."""

    info: np.ndarray


@njit(inline="always")
def scribble_kernel(state, qp, U):
    """Against the kernel contract: writes every field of its QP (bounds widened, the rest
    scrambled) and answers x = 10, 'solved'."""
    n, m = qp.c.shape[0], qp.rdot.shape[0]
    for i in range(n):
        U[i] = 10.0
        qp.c[i] = -1.0
        qp.lb[i] = -1e9
        qp.ub[i] = 1e9
        for j in range(n):
            qp.H[i, j] = 3.0
        for r in range(m):
            qp.J[r, i] = 0.0
    for r in range(m):
        qp.rdot[r] = 0.0
        U[n + r] = 0.0
    state.info[0] = 0.0
    return np.int64(Status.SOLVED), np.int64(1)


register_kernel(ScribbleState, scribble_kernel)


def _scribble_state(n, m, settings, H=None, warm=True) -> ScribbleState:
    return ScribbleState(np.full(INFO_SIZE, np.nan))


def test_a_numba_plugin_writing_into_its_inputs_changes_no_other_solvers_results():
    # numba lets a kernel write into the arrays it is handed: a plug-in's stream pass runs
    # over a private copy of the stream, solve_qp over a copy of the caller's QP; its
    # answers are judged on the untouched arrays, and dual-newton's answers along the same
    # stream object after it equal those before it
    stream = subproblems("four_petals", max_steps=40)
    before = [np.copy(a) for a in stream.arrays()]
    dn_before = solve_along(stream, "dual-newton", "high")
    register(CompiledSolver("scribble-numba", Family.NUMBA_PLUGIN, {}, _scribble_state))
    try:
        along = solve_along(stream, "scribble-numba", "high")
        assert (along.status == Status.FAILED).all(), along.message
        assert "violates the constraints" in along.message, along.message
        assert (along.x[:, 0] == 10.0).all()
        qp = stream.qp(3)
        kept = [np.copy(a) for a in qp]
        sol = solve_qp("scribble-numba", qp, preset="high")
        assert sol.status == Status.FAILED, sol.message
        for a, b in zip(qp, kept, strict=True):
            assert np.array_equal(a, b)
    finally:
        unregister("scribble-numba")
    for a, b in zip(stream.arrays(), before, strict=True):
        assert np.array_equal(a, b)
    dn_after = solve_along(stream, "dual-newton", "high")
    assert np.array_equal(dn_after.x, dn_before.x) and dn_after.passed.all()
