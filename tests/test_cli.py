"""End-to-end: the command line, the results store, resume and failure isolation."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import rmpbench
from rmpbench.cli import main
from rmpbench.quick import quick
from rmpbench.run import execute
from rmpbench.run_config import run_config
from rmpbench.scenario import load_scenario
from rmpbench.tracking import track

QUICK_TAU = quick().tau


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    args = ["run", "--scenarios", "four_petals", "--solvers", "E47,daqp", "--quick"]
    code = main([*args, "--out", str(out), "--preset", "paper", "--no-front"])
    return code, out


@pytest.mark.slow
def test_quick_run_writes_report_tables_and_figures(quick_run):
    code, out = quick_run
    assert code == 0
    report = (out / "report.md").read_text()
    assert "## Paper vs rmpbench" in report and "Cross-validation" in report
    for name in ("timing", "tracking", "drift", "xval", "cases"):
        assert (out / "results" / f"{name}.csv").is_file(), name
        assert (out / "results" / f"{name}.parquet").is_file(), name
    assert (out / "results" / "xval_steps.parquet").is_file()
    assert not (out / "results" / "xval_steps.csv").exists()
    for fig in ("paths.png", "errors_four_petals.png", "solve_time_four_petals.png"):
        assert (out / "figures" / fig).stat().st_size > 1000, fig
    env = json.loads((out / "environment.json").read_text())
    assert env["packages"]["numba"] and env["cores"] >= 1


@pytest.mark.slow
def test_reported_drift_and_error_equal_a_direct_track_call(quick_run):
    _, out = quick_run
    tracking = pd.read_csv(out / "results" / "tracking.csv")
    sc = load_scenario("four_petals", tau=QUICK_TAU)
    for solver in ("E47", "daqp"):
        row = tracking[tracking.solver == solver].iloc[0]
        direct = track(sc, solver).metrics()
        assert row.drift_norm == pytest.approx(direct["drift_norm"], rel=1e-12, abs=1e-15)
        assert row.max_position_error == pytest.approx(direct["max_position_error"], rel=1e-12)


@pytest.mark.slow
def test_cross_validation_agrees_with_independent_solves_of_the_stored_stream(quick_run):
    import qpsolvers

    _, out = quick_run
    xval = pd.read_parquet(out / "results" / "xval.parquet").set_index("solver")
    steps = pd.read_parquet(out / "results" / "xval_steps.parquet")
    with np.load(out / "streams" / "four_petals.npz") as d:
        H, c, J, rdot, lb, ub, x_ref = (d[k] for k in ("H", "c", "J", "rdot", "lb", "ub", "x_ref"))
    # 15 s at τ = 20 ms is 750 steps; every 5th is cross-validated
    assert len(c) == 150 and (xval.problems == 150).all()
    tight = {"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10}
    errors = []
    for k in range(len(c)):
        args = {"P": H[k], "q": c[k], "A": J[k], "b": rdot[k], "lb": lb[k], "ub": ub[k]}
        x_peer = qpsolvers.solve_qp(**args, solver="clarabel", **tight)
        x_daqp = qpsolvers.solve_qp(**args, solver="daqp")
        # the stream's verified optimum is the optimum a peer solver finds
        assert np.max(np.abs(x_ref[k] - x_peer)) < 1e-7, k
        errors.append(np.max(np.abs(x_daqp - x_peer)))
    errors = np.array(errors)
    row = xval.loc["daqp"]
    tol = rmpbench.load_preset("paper").success_tol
    assert row.success_rate == pytest.approx(np.mean(errors <= tol))
    assert row.x_error_worst == pytest.approx(errors.max(), abs=1e-7)
    assert len(steps[steps.solver == "daqp"]) == 150


class _Stop(Exception):
    pass


def _config(out, **kw):
    return run_config(["five_star"], ["E47", "M4", "daqp"], out=str(out), quick=True,
                      preset="paper", front=False, **kw)  # fmt: skip


def _stable(out):
    cols = ["scenario", "solver", "drift_norm", "max_position_error", "iterations_mean"]
    a = pd.read_csv(out / "results" / "tracking.csv")[cols]
    b = pd.read_csv(out / "results" / "xval.csv")[
        ["scenario", "solver", "success_rate", "x_error_worst", "violation_worst"]
    ]
    return a, b


@pytest.mark.slow
def test_resume_computes_only_the_rest_and_gives_identical_tables(tmp_path):
    full = tmp_path / "full"
    execute(_config(full))
    rmpbench.report.write_report(full)

    part = tmp_path / "part"
    seen = []

    def stop_after_three(case, row):
        seen.append(case.key)
        if len(seen) == 3:
            raise _Stop

    with pytest.raises(_Stop):
        execute(_config(part), progress=stop_after_three)
    rows = execute(_config(part), resume=True)
    assert {r["key"] for r in rows}.isdisjoint(seen)
    assert len(rows) == len(_config(part).cases()) - 3
    rmpbench.report.write_report(part)
    for a, b in zip(_stable(full), _stable(part), strict=True):
        pd.testing.assert_frame_equal(a, b)


@pytest.mark.slow
def test_a_raising_solver_is_reported_and_the_run_goes_on(tmp_path):
    class Exploding:
        name = "exploding"
        family = "qpsolvers"

        def solve(self, qp, settings, warm_start=None):
            raise RuntimeError("kaboom")

    rmpbench.register(Exploding())
    try:
        code = main(
            [
                "run",
                "--scenarios",
                "five_star",
                "--solvers",
                "exploding,E47",
                "--quick",
                "--no-front",
                "--no-paper",
                "--out",
                str(tmp_path),
            ]
        )
    finally:
        rmpbench.registry.unregister("exploding")
    assert code == 0
    tracking = pd.read_csv(tmp_path / "results" / "tracking.csv")
    bad = tracking[tracking.solver == "exploding"].iloc[0]
    assert bad.status == "failed" and "kaboom" in bad.message
    assert tracking[tracking.solver == "E47"].iloc[0].status == "ok"
    xval = pd.read_csv(tmp_path / "results" / "xval.csv")
    assert xval[xval.solver == "exploding"].iloc[0].success_rate == 0.0
    assert np.isfinite(xval[xval.solver == "E47"].iloc[0].x_error_worst)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scenarios", "moon"], "valid scenarios: five_star"),
        (["--solvers", "gurobi9"], "valid solvers: 94LVI, E47"),
        (["--preset", "ultra"], "valid presets: high, paper"),
    ],
)
def test_cli_errors_exit_2_and_name_the_valid_choices(args, needle, capsys, tmp_path):
    assert main(["run", *args, "--out", str(tmp_path)]) == 2
    assert needle in capsys.readouterr().err


def test_console_script_lists_solvers():
    res = subprocess.run(
        [sys.executable, "-m", "rmpbench.cli", "list", "solvers"],
        capture_output=True,
        text=True,
        check=True,
    )
    for name in ("94LVI", "M6", "daqp", "osqp"):
        assert name in res.stdout
