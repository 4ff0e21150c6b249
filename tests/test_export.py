"""`rmpbench export`: the verified subproblem streams as a qpbenchmark test set.

One small export (two scenarios, one given as a .toml path whose name needs sanitising, at the
`--quick` control step, one step in ten) is checked file by file, loaded through the generated
test set, solved again by an independent solver, and run by qpbenchmark itself.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import qpsolvers

from rmpbench.cli import main
from rmpbench.data import data_dir
from rmpbench.export import OPTIMA_COLUMNS, TEST_SET_CLASS, export_streams

HAVE_QPBENCHMARK = importlib.util.find_spec("qpbenchmark") is not None
needs_qpbenchmark = pytest.mark.skipif(
    not HAVE_QPBENCHMARK, reason="qpbenchmark is not installed (pip install rmpbench[export])"
)

STRIDE = 10
SCENARIOS = ("four_petals", "petals_joint5")  # the second from the file petals-joint5.toml


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    """Export four_petals and a copy of four_petals_joint5_limit named petals-joint5.toml."""
    root = tmp_path_factory.mktemp("export")
    toml = root / "petals-joint5.toml"
    shutil.copy(data_dir("scenarios") / "four_petals_joint5_limit.toml", toml)
    out = root / "out"
    args = ["export", "--scenarios", f"four_petals,{toml}", "--quick", "--stride", str(STRIDE)]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def optima(export) -> pd.DataFrame:
    return pd.read_parquet(export / "optima.parquet")


@pytest.fixture(scope="module")
def test_set(export):
    """An instance of the generated TestSet, imported as a file (as qpbenchmark does)."""
    pytest.importorskip("qpbenchmark", reason="qpbenchmark is not installed")
    spec = importlib.util.spec_from_file_location(
        "rmp_streams_under_test", export / "rmp_streams.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, TEST_SET_CLASS)()


def test_export_writes_problems_optima_and_readme(export, optima):
    files = sorted(p.stem for p in (export / "problems").glob("*.npz"))
    assert list(optima.columns) == list(OPTIMA_COLUMNS)
    assert sorted(optima["name"]) == files
    assert list(optima["scenario"].unique()) == list(SCENARIOS)
    for name, step, scenario in optima[["name", "step", "scenario"]].itertuples(index=False):
        assert name == f"{scenario}_{step:06d}"
    assert (optima["n"] == 6).all() and (optima["m"] == 3).all()
    assert all(
        len(x) == 6 and len(a) == 6 for x, a in zip(optima.x_opt, optima.active, strict=True)
    )
    assert all(len(y) == 3 for y in optima.dual_opt)
    # the joint-limit scenario has active bounds, the free one has none
    active = optima.groupby("scenario")["active"].apply(lambda s: int(np.any(np.stack(s))))
    assert active["petals_joint5"] == 1 and active["four_petals"] == 0
    readme = (export / "README.md").read_text()
    assert "rmp_streams.py run" in readme and "optima.parquet" in readme
    source = (export / "rmp_streams.py").read_text()
    assert f"class {TEST_SET_CLASS}(qpbenchmark.TestSet)" in source
    assert "sparse_only" in source and f"STRIDE = {STRIDE}" in source


def test_previous_links_form_one_chain_per_scenario_in_step_order(optima):
    for scenario, rows in optima.groupby("scenario", sort=False):
        steps = rows["step"].to_numpy()
        assert steps[0] == 0 and np.all(np.diff(steps) == STRIDE), scenario
        assert pd.isna(rows["previous"].iloc[0])
        assert list(rows["previous"].iloc[1:]) == list(rows["name"].iloc[:-1])
    # following the links from each chain's end visits every problem exactly once
    link = {n: None if pd.isna(p) else p for n, p in zip(optima.name, optima.previous, strict=True)}
    visited = []
    for end in set(optima["name"]) - set(optima["previous"].dropna()):
        node = end
        while node is not None:
            visited.append(node)
            node = link[node]
    assert sorted(visited) == sorted(optima["name"])
    assert len(set(optima["name"]) - set(optima["previous"].dropna())) == len(SCENARIOS)


@needs_qpbenchmark
def test_test_set_yields_every_problem_in_sequence(test_set, optima):
    problems = list(test_set)
    assert len(problems) == len(optima) == test_set.count_problems()
    assert [p.name for p in problems] == list(optima["name"])  # the stable order
    assert test_set.sparse_only is False
    assert "rmpbench" in test_set.description and "four_petals" in test_set.description
    assert "high_accuracy" in test_set.description and "tau = 0.02" in test_set.description
    assert set(test_set.tolerances) == set(test_set.solver_settings)
    p = problems[0]
    assert p.G is None and p.h is None and p.P.shape == (6, 6) and p.A.shape == (3, 6)


@needs_qpbenchmark
def test_optima_agree_with_an_independent_solver(test_set, optima):
    solver = "clarabel" if "clarabel" in qpsolvers.available_solvers else "daqp"
    settings = (
        {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
        if solver == "clarabel"
        else {}
    )
    rows = optima.set_index("name")
    for problem in test_set:
        row = rows.loc[problem.name]
        x_opt, y_opt = np.asarray(row.x_opt), np.asarray(row.dual_opt)
        sol = qpsolvers.solve_problem(problem, solver=solver, **settings)
        assert sol.found, problem.name
        assert np.max(np.abs(sol.x - x_opt)) <= 1e-6, problem.name
        cost = 0.5 * sol.x @ problem.P @ sol.x + problem.q @ sol.x
        assert cost == pytest.approx(row.optimal_cost, rel=1e-8, abs=1e-12), problem.name
        assert np.max(np.abs(sol.y - y_opt)) <= 1e-5, problem.name  # qpsolvers' sign
        # the exported optimum meets qpbenchmark's high-accuracy tolerances itself
        ref = qpsolvers.Solution(problem)
        ref.found, ref.x, ref.y = True, x_opt, y_opt
        ref.z_box = -(problem.P @ x_opt + problem.q + problem.A.T @ y_opt)
        # complementarity: a bound carries a multiplier only where it is marked active
        assert np.all(np.asarray(row.active) | (np.abs(ref.z_box) <= 1e-9)), problem.name
        assert max(ref.primal_residual(), ref.dual_residual(), ref.duality_gap()) <= 1e-9


@pytest.mark.slow
@needs_qpbenchmark
def test_qpbenchmark_runs_the_export_with_two_solvers(test_set, tmp_path):
    import qpbenchmark

    results = qpbenchmark.Results(tmp_path / "rmp_streams.csv", test_set)
    for solver in ("daqp", "osqp"):
        qpbenchmark.run(test_set, results, only_solver=solver)
    report = tmp_path / "rmp_streams.md"
    qpbenchmark.Report("rmpbench-tests", results).write(str(report))

    df = pd.read_csv(tmp_path / "rmp_streams.csv")
    count, settings = test_set.count_problems(), len(test_set.solver_settings)
    assert set(df["solver"]) == {"daqp", "osqp"}
    assert df.groupby("solver").size().to_dict() == {
        "daqp": count * settings,
        "osqp": count * settings,
    }
    tol = test_set.tolerances
    success = results.build_success_rate_df(
        {k: t.primal for k, t in tol.items()},
        {k: t.dual for k, t in tol.items()},
        {k: t.gap for k, t in tol.items()},
    )
    assert (success.loc["daqp"] == 100.0).all(), success
    text = report.read_text()
    assert "# rmpbench RMP subproblem streams" in text
    assert "| daqp |" in text and "| osqp |" in text


@pytest.mark.slow
@needs_qpbenchmark
def test_the_test_set_file_runs_as_a_qpbenchmark_script(export, tmp_path):
    """`python rmp_streams.py run`: qpbenchmark's own command line, in a copy of the export."""
    copy = tmp_path / "copy"
    shutil.copytree(export, copy)
    done = subprocess.run(
        [sys.executable, "rmp_streams.py", "run", "--solver", "daqp", "--author", "rmpbench-tests"],
        cwd=copy,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    df = pd.read_csv(copy / "results" / "rmp_streams.csv")
    settings = df["settings"].nunique()
    assert settings == 4 and len(df) == settings * len(list((copy / "problems").glob("*.npz")))
    assert df["found"].all()
    assert (copy / "results" / "rmp_streams.md").is_file()


def test_export_again_replaces_the_problems(tmp_path):
    export_streams(["four_petals"], tmp_path, stride=150, quick=True)
    export_streams(["four_petals"], tmp_path, stride=250, quick=True)
    optima = pd.read_parquet(tmp_path / "optima.parquet")
    files = sorted(p.stem for p in (tmp_path / "problems").glob("*.npz"))
    assert sorted(optima["name"]) == files and list(optima["step"]) == [0, 250, 500]


def test_optima_parquet_has_typed_columns_and_the_export_settings(export):
    """optima.parquet is read by tools without rmpbench: its list columns are Arrow lists of
    numbers and booleans (not JSON text, as a CSV would hold them) and its metadata say how
    the export was made. Fails if the optima are written untyped or lose their metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(export / "optima.parquet")
    kinds = {f.name: f.type for f in table.schema}
    assert list(kinds) == list(OPTIMA_COLUMNS)
    assert kinds["x_opt"] == pa.list_(pa.float64()) and kinds["dual_opt"] == pa.list_(pa.float64())
    assert kinds["active"] == pa.list_(pa.bool_())
    assert kinds["optimal_cost"] == pa.float64() and kinds["step"] == pa.int64()
    assert kinds["name"] == kinds["previous"] == kinds["scenario"] == pa.string()
    meta = json.loads(table.schema.metadata[b"rmpbench"])
    assert meta["scenarios"] == list(SCENARIOS) and meta["stride"] == STRIDE
    assert meta["quick"] is True and set(meta["tau"]) == set(SCENARIOS)
    assert not (export / "optima.csv").exists()


def test_bad_arguments_exit_2(tmp_path, capsys):
    out = str(tmp_path / "x")
    assert main(["export", "--scenarios", "nowhere", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'nowhere'" in err and "four_petals" in err
    assert main(["export", "--scenarios", "four_petals", "--stride", "0", "--out", out]) == 2
    assert "--stride" in capsys.readouterr().err
    with pytest.raises(ValueError, match="stride"):
        export_streams(["four_petals"], tmp_path, stride=0)
    with pytest.raises(ValueError, match="both exported as"):
        export_streams(["four_petals", "four_petals"], tmp_path)
    assert not (tmp_path / "x").exists()
