"""Settings are checked for every solver family, "solved" means optimal at the preset's
accuracy at any data scale, and no adapter can take the process down."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import rmpbench
from rmpbench.checks import kkt_residuals
from rmpbench.problem import Solution, SolverContractError
from rmpbench.registry import solve_qp
from rmpbench.sample_problems import rmp_qps
from rmpbench.scenario import load_scenario
from rmpbench.status import Status
from rmpbench.tracking import track

ARGS = (np.eye(2), np.zeros(2), np.ones((1, 2)), [1.0], -np.ones(2), np.ones(2))

#: A misspelt setting per family, and a valid name the error must list.
MISSPELT = [
    ("E47", "max_iters", "max_iter"),
    ("daqp-compiled", "primal_tols", "primal_tol"),
    ("osqp-compiled", "eps_abss", "eps_abs"),
    ("piqp", "eps_abss", "eps_abs"),
    ("highs", "primal_feasibility_tolerancee", "primal_feasibility_tolerance"),
    ("osqp", "polish", "polishing"),
    ("daqp-native", "iter_limits", "iter_limit"),
    ("osqp-native", "max_iters", "max_iter"),
    ("proxqp-native", "epsabs", "eps_abs"),
    ("cvxpy-clarabel", "tol_gap", "tol_gap_abs"),
]


@pytest.mark.parametrize(("solver", "wrong", "valid"), MISSPELT)
def test_an_unknown_setting_names_itself_and_the_valid_ones(solver, wrong, valid):
    with pytest.raises(ValueError, match=rf"{solver}: unknown setting\(s\) '{wrong}'.*{valid}"):
        rmpbench.solve(solver, *ARGS, **{wrong: 1})


@pytest.mark.parametrize("solver", ["E47", "piqp", "daqp-compiled"])
def test_track_checks_settings_before_it_runs(solver):
    sc = load_scenario("four_petals", tau=0.05)
    with pytest.raises(ValueError, match="unknown setting"):
        track(sc, solver, max_iters=1)


@pytest.mark.parametrize(
    ("solver", "settings", "needle"),
    [
        ("E47", {"tol": -1}, "'tol' must be > 0"),
        ("E47", {"tol": 0.0}, "'tol' must be > 0"),
        ("M6", {"max_iter": 0}, "'max_iter' must be ≥ 1"),
        ("osqp", {"eps_abs": -1e-3}, "'eps_abs' must be ≥ 0"),
        ("osqp-compiled", {"max_iter": 0.5}, "must be an integer"),
        ("daqp", {"primal_tol": float("nan")}, "must be finite"),
    ],
)
def test_invalid_values_are_errors(solver, settings, needle):
    with pytest.raises(ValueError, match=needle):
        rmpbench.solve(solver, *ARGS, **settings)


@pytest.mark.parametrize("preset", ["nope", None, ""])
def test_a_preset_that_does_not_exist_is_an_error(preset):
    with pytest.raises(ValueError, match="preset"):
        rmpbench.solve("E47", *ARGS, preset=preset)


@pytest.mark.parametrize("solver", rmpbench.available_solvers())
def test_a_warm_start_of_the_wrong_shape_is_an_error_for_every_solver(solver):
    with pytest.raises(ValueError, match=r"warm_start: expected shape \(3,\) or \(2,\)"):
        rmpbench.solve(solver, *ARGS, warm_start=np.zeros(5))


def test_register_and_a_broken_solver_give_clear_errors():
    with pytest.raises(TypeError, match="not a solver"):
        rmpbench.register(None)

    class Sloppy:
        name = "sloppy"
        family = "plugin"

        def solve(self, qp, settings, warm_start=None):
            return Solution(solver=self.name, status="done", x=np.zeros(qp.n))

    rmpbench.register(Sloppy())
    try:
        with pytest.raises(SolverContractError, match="'done' is not a status"):
            rmpbench.solve("sloppy", *ARGS)
    finally:
        rmpbench.registry.unregister("sloppy")


def test_track_takes_a_scenario_name_and_rejects_anything_else():
    by_name = track("four_petals", "E47", max_steps=30)
    assert by_name.scenario == "four_petals" and by_name.steps == 30
    with pytest.raises(TypeError, match="expected a Scenario or a scenario name"):
        track(42, "E47")


def test_nu_below_remark_1_is_an_error_unless_allowed(tmp_path):
    sc = load_scenario("four_petals")
    with pytest.raises(ValueError, match="below Remark 1's bound"):
        load_scenario("four_petals", nu=0.5 * sc.nu)
    assert load_scenario("four_petals", nu=0.5 * sc.nu, allow_small_nu=True).nu == 0.5 * sc.nu


def test_proxqp_native_warm_start_on_a_fresh_workspace_does_not_crash():
    # this call killed the process with SIGSEGV (ProxQP read an empty previous result)
    code = """
import numpy as np, rmpbench
J = np.ones((3, 6)); J[1, 0] = 2; J[2, 1] = 3
args = (np.eye(6), np.zeros(6), J, [0.1, 0.2, 0.3], -np.ones(6), np.ones(6))
a = rmpbench.solve("proxqp-native", *args, warm_start=np.zeros(6))
b = rmpbench.solve("proxqp-native", np.eye(4), np.zeros(4), np.eye(2, 4) + 1, [0.1, 0.2],
                   -np.ones(4), np.ones(4), warm_start=np.zeros(4))
print(a.status.label, b.status.label)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["solved", "solved"]


SCALES = [1e-8, 1e-4, 1.0, 1e4, 1e8]


@pytest.mark.parametrize("scale", SCALES)
def test_solved_means_within_success_tol_at_every_data_scale(scale):
    """H, c, J, rdot scaled together leave x* where it is; whatever a solver labels solved
    must still be within the preset's success_tol of it (the verified optimum of the
    unscaled problem, an independent value)."""
    qp = rmp_qps(3, seed=4)[2]
    ref = rmpbench.reference(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub)
    scaled = rmpbench.make_qp(
        scale * qp.H, scale * qp.c, scale * qp.J, scale * qp.rdot, qp.lb, qp.ub
    )
    for solver in rmpbench.available_solvers():
        sol = solve_qp(solver, scaled, preset="high")
        if sol.solved:
            err = float(np.max(np.abs(sol.x - ref.x)))
            assert err <= 1e-6, f"{solver} at scale {scale:g}: solved but {err:.2g} off"
            assert sol.extras["kkt"]["kkt"] <= 1e-6


def test_an_inexact_answer_is_relabelled_with_its_residuals():
    qp = rmp_qps(2)[1]
    s = 1e-8
    scaled = rmpbench.make_qp(s * qp.H, s * qp.c, s * qp.J, s * qp.rdot, qp.lb, qp.ub)
    # at the paper's rule ‖e(U)‖₂ ≤ 1e-3, E47 stops at U = 0 on data this small
    sol = solve_qp("E47", scaled, preset="paper")
    assert sol.iterations == 0
    assert sol.status == Status.INACCURATE
    assert sol.extras["kkt"]["kkt"] > 0.1 and "scaled KKT residual" in sol.message


def test_kkt_residuals_are_zero_at_the_optimum_and_scale_free(rmp_problems):
    for qp, ref in list(zip(*rmp_problems, strict=True))[:20]:
        base = kkt_residuals(qp, ref.x, ref.dual)["kkt"]
        assert base <= 1e-10
        for s in (1e-6, 1e6):
            scaled = rmpbench.make_qp(s * qp.H, s * qp.c, s * qp.J, s * qp.rdot, qp.lb, qp.ub)
            # the same x and ς are the optimum of the scaled problem: the same residual
            assert kkt_residuals(scaled, ref.x, ref.dual)["kkt"] == pytest.approx(base, abs=1e-12)
        # a point moved off the optimum along the null space of J keeps Jx = rdot and the
        # bounds (it is small) but is not optimal: the dual residual shows it
        null = np.linalg.svd(qp.J)[2][-1]
        moved = ref.x + 1e-3 * null
        if qp.bound_violation(moved) == 0.0:
            assert kkt_residuals(qp, moved, ref.dual)["dual"] > 1e-5
