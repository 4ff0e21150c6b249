"""The analysis and benchmark helpers against independent computations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rmpbench.analysis import (
    analysis_plan,
    convergence,
    linear_rate,
    representative,
    theorem3,
)
from rmpbench.bench import fit_exponents, planar_scenario
from rmpbench.cli import main
from rmpbench.fidelity.m3_study import OTHERS, m3_readings
from rmpbench.fidelity.readings import M3_READINGS
from rmpbench.plpe.form import dense_rule, plpe_form
from rmpbench.plpe.methods import METHODS
from rmpbench.problem import QP_FIELDS, make_qp
from rmpbench.scenario import load_scenario
from rmpbench.stream import QPStack, SubproblemStream, subproblems
from rmpbench.tracking import track


@pytest.fixture(scope="module")
def stream():
    return subproblems(load_scenario("five_star_joint5_limit", tau=0.02))


def test_compiled_traces_follow_the_dense_iteration_of_the_paper(stream):
    k = representative(stream, 1)[0]
    conv = convergence(stream, [k], 40)
    qp = stream.qp(k)
    form = plpe_form(qp)
    for method in METHODS:
        row = conv[(conv.method == method) & (conv.start == "cold")].iloc[0]
        U = np.zeros(qp.n + qp.m)
        dense = []
        for _ in range(min(len(row.trace), 30)):
            e = form.error(U)
            dense.append(np.linalg.norm(e))
            d, rho = dense_rule(method, form, e)
            U = U - rho * d
        assert np.allclose(row.trace[: len(dense)], dense, rtol=1e-6, atol=1e-12), method


def test_linear_rate_of_a_geometric_sequence():
    assert linear_rate(0.5 ** np.arange(60)) == pytest.approx(0.5)
    assert linear_rate(np.array([1.0])) is None


def test_theorem3_check_finds_the_exact_counterexample():
    """On the one-variable problem where (28) fails for M5 at iteration 5 in exact rational
    arithmetic (rmpbench.fidelity), the float check of the analysis must see it fail, and
    must see it hold on the iterations before."""
    from rmpbench.fidelity import theorem3_counterexample

    ex = theorem3_counterexample()
    qp = make_qp(*(np.array(ex["data"][k], dtype=float) for k in QP_FIELDS))
    stream = SubproblemStream(
        scenario="counterexample",
        qps=QPStack(*(a[np.newaxis] for a in qp)),
        x_ref=np.zeros((1, 1)),
        dual_ref=np.zeros((1, 1)),
        active=np.zeros((1, 1), dtype=bool),
        step=np.zeros(1, dtype=int),
        theta=np.zeros((2, 1)),
    )
    table = theorem3(stream, [0], ex["failing_iteration"])
    m5 = table[table.method == "M5"].iloc[0]
    assert m5.iterations_checked == ex["failing_iteration"]
    assert m5.share_holding == 1.0  # k = 0 … failing − 1 hold
    table = theorem3(stream, [0], ex["failing_iteration"] + 1)
    m5 = table[table.method == "M5"].iloc[0]
    assert m5.share_holding == pytest.approx(5 / 6)
    # the analysis scales the violation by max(1, ‖U_k − U*‖²_G) = 1 here: the exact excess
    last = ex["rows"][-1]
    assert m5.worst_relative_violation == pytest.approx(
        float(last["after"] - last["bound"]), rel=1e-6
    )


def test_representative_steps_prefer_active_bounds(stream):
    steps = representative(stream, 3)
    assert all(stream.active[k].any() for k in steps)


def test_fit_exponents_recovers_a_power_law():
    rows = [{"n": n, "solver": "x", "us_per_step": 3.0 * n**1.5} for n in (4, 8, 16, 32)]
    assert fit_exponents(rows)["x"] == pytest.approx(1.5)


def test_planar_scaling_scenario_tracks():
    tr = track(planar_scenario(8), "E47", preset="high", max_steps=200)
    assert tr.n_failed_steps == 0
    assert tr.theta.shape == (201, 8)


@pytest.mark.slow
def test_analyze_cli_writes_the_section_into_a_run_report(tmp_path, monkeypatch):
    """The command's path end to end, each study on a smaller plan than --quick's (the
    studies' values are checked above and in test_fidelity and test_structured)."""
    import rmpbench.analysis

    small = replace(
        analysis_plan(quick=True),
        representative_steps=1,
        convergence_iterations=500,
        theorem3_iterations=50,
        paper_paths=("four_petals",),
        lambdas=(0.0, 4.0),
        accuracy_tols=(1e-3,),
        accuracy_taus=(0.02,),
        accuracy_kappas=(0.0,),
        stress_solvers=("E47", "daqp"),
        m3_repeats=1,
        m3_methods=("M3-literal", "E47"),
        structured_streams=("four_petals",),
        efficiency_repeats=1,
    )
    monkeypatch.setattr(rmpbench.analysis, "analysis_plan", lambda quick=False: small)
    assert (
        main(
            [
                "run",
                "--scenarios",
                "five_star_joint5_limit",
                "--solvers",
                "E47",
                "--quick",
                "--no-front",
                "--no-paper",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert (
        main(
            ["analyze", "--scenarios", "five_star_joint5_limit", "--quick", "--out", str(tmp_path)]
        )
        == 0
    )
    report = (tmp_path / "report.md").read_text()
    assert "Analysis: the paper's claims against the data" in report
    assert "Theorem 3" in report
    assert (tmp_path / "analysis" / "convergence_five_star_joint5_limit.png").is_file()


def test_the_analysis_plans_are_read_whole_and_quick_is_the_smaller():
    full, quick = analysis_plan(), analysis_plan(quick=True)
    assert full.convergence_iterations > quick.convergence_iterations
    assert full.theorem3_iterations > quick.theorem3_iterations
    assert set(quick.accuracy_taus) < set(full.accuracy_taus)
    assert full.paper_paths == ("four_petals", "five_star")
    # M3's study ranks each reading among the paper's other five methods in both plans
    for plan in (full, quick):
        assert set(plan.m3_methods) == set(M3_READINGS) | set(OTHERS)


@pytest.mark.parametrize("methods", [("M3-literal",), ("E47", "M7"), ()])
def test_m3_readings_refuses_methods_it_cannot_rank(methods):
    with pytest.raises(ValueError, match="methods: expected E47"):
        m3_readings(quick=True, methods=methods)
