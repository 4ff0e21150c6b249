"""The one KKT check (rmpbench.kkt) against computations of its own: a QP small enough to
solve by hand, answers that break one condition each with their residuals worked out on
paper, and DAQP's multipliers (through qpsolvers) on random QPs."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from rmpbench.kkt import answer_residuals, kkt_residuals, residual_work
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.sample_problems import random_qps

#: min ½‖x‖² + cᵀx s.t. x₁ + x₂ + x₃ = 1.25, 0 ≤ x ≤ 1. With ς = −0.5, x = clip(ς − c) =
#: (1, 0.25, 0) sums to 1.25, so it is the optimum; g = x + c − ς = (−0.5, 0, 1.5): x₁ on its
#: upper bound (℘⁺₁ = 0.5), x₃ on its lower (℘⁻₃ = 1.5), x₂ free. x_ref = 1 and
#: g_ref = ‖c‖∞ = 2 for every answer below.
QP3 = make_qp(np.eye(3), [-2.0, -0.75, 1.0], [[1.0, 1.0, 1.0]], [1.25], np.zeros(3), np.ones(3))
X_STAR, DUAL_STAR = np.array([1.0, 0.25, 0.0]), np.array([-0.5])
D = 1e-3

#: (answer, dual or None for the fitted one, the residuals worked out by hand)
CASES = {
    "optimum": (X_STAR, DUAL_STAR, {"primal": 0.0, "bounds": 0.0, "dual": 0.0}),
    "optimum, fitted dual": (X_STAR, None, {"primal": 0.0, "bounds": 0.0, "dual": 0.0}),
    # Jx − rdot = D; g₂ = D with x₂ = 0.25 + D off its lower bound
    "equality": ([1.0, 0.25 + D, 0.0], DUAL_STAR, {"primal": D / (1.25 + D), "dual": D / 2}),
    # x₁ = 1 + D above ub (x_ref = 1 + D); g₂ = −D with x₂ 0.75 + D below its upper bound
    "bound": ([1 + D, 0.25 - D, 0.0], DUAL_STAR, {"bounds": D / (1 + D), "dual": D / 2}),
    # feasible, not stationary: g = (−0.6, 0.1, 1.5); x₁ is 0.1 from the bound g₁ < 0 needs
    "stationarity": ([0.9, 0.35, 0.0], DUAL_STAR, {"primal": 0.0, "bounds": 0.0, "dual": 0.1}),
    # x₁ on its lower bound, x₃ free: the fitted ς = x₃ + c₃ = 1.25, g₁ = −3.25 < 0 (℘⁻₁ < 0)
    # and x₁ is 1 from the upper bound a negative g₁ needs: min(3.25 / 2, 1)
    "dual sign": ([0.0, 1.0, 0.25], None, {"primal": 0.0, "bounds": 0.0, "dual": 1.0}),
    # x₃ = D off the bound its multiplier g₃ = 1.5 + D holds it to: min((1.5 + D) / 2, D)
    "complementarity": ([1.0, 0.25 - D, D], DUAL_STAR, {"primal": 0.0, "dual": D}),
    # the same answer with ς fitted on x₂, x₃: ς = ((x₂ + c₂) + (x₃ + c₃)) / 2 = 0.25, so
    # g₂ = −0.75 − D with x₂ 0.75 + D from its upper bound
    "complementarity, fitted dual": ([1.0, 0.25 - D, D], None, {"dual": (0.75 + D) / 2}),
}


@pytest.mark.parametrize("case", CASES)
def test_each_condition_has_the_residual_worked_out_by_hand(case):
    x, dual, want = CASES[case]
    got = kkt_residuals(QP3, np.array(x), dual)
    want = {"primal": 0.0, "bounds": 0.0, "dual": 0.0, **want}
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-15), (case, key, got)
    assert got["kkt"] == pytest.approx(max(want.values()), rel=1e-9, abs=1e-15)


def test_an_answer_that_is_not_a_finite_vector_has_infinite_residuals():
    for x in (np.array([1.0, np.nan, 0.0]), np.zeros(4)):
        assert set(kkt_residuals(QP3, x, DUAL_STAR).values()) == {np.inf}


def test_a_dual_that_is_not_finite_is_fitted():
    fitted = kkt_residuals(QP3, np.array([0.0, 1.0, 0.25]), None)
    assert kkt_residuals(QP3, np.array([0.0, 1.0, 0.25]), np.array([np.nan])) == fitted


def test_the_reference_of_the_hand_solved_qp_is_its_optimum():
    ref = reference_qp(QP3)
    np.testing.assert_allclose(ref.x, X_STAR, atol=1e-14)
    np.testing.assert_allclose(ref.dual, DUAL_STAR, atol=1e-14)
    np.testing.assert_allclose(ref.z_upper, [0.5, 0.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(ref.z_lower, [0.0, 0.0, 1.5], atol=1e-14)
    assert ref.kkt["kkt"] <= 1e-10


def _daqp(qp):
    problem = qpsolvers.Problem(qp.H, qp.c, None, None, qp.J, qp.rdot, qp.lb, qp.ub)
    sol = qpsolvers.solve_problem(problem, solver="daqp")
    assert sol.found
    return sol


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="needs daqp")
def test_daqps_multipliers_pass_and_the_fitted_dual_is_daqps():
    """qpsolvers' stationarity is Hx + c + Jᵀy + z_box = 0, so ς = −y and g = −z_box."""
    strict = 0
    for qp in random_qps(40, seed=7):
        sol = _daqp(qp)
        x, dual = sol.x, -sol.y
        g = qp.H @ x + qp.c - qp.J.T @ dual
        np.testing.assert_allclose(g, -sol.z_box, atol=1e-9 * max(1.0, np.max(np.abs(g))))
        assert kkt_residuals(qp, x, dual)["kkt"] < 1e-9
        work, out = residual_work(qp.n, qp.m), np.zeros(5)
        arrays = (qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub, x, np.full(qp.m, np.nan))
        answer_residuals(*arrays, False, work, out)
        assert out[3] < 1e-9
        free = (x - qp.lb > 1e-6) & (qp.ub - x > 1e-6)
        if np.linalg.matrix_rank(qp.J[:, free]) == qp.m:  # the fit is unique
            np.testing.assert_allclose(work[5], dual, rtol=1e-7, atol=1e-9)
            strict += 1
        # the opposite sign convention fails wherever y matters
        if np.max(np.abs(qp.J.T @ sol.y)) > 1e-3 * np.max(np.abs(qp.c)):
            assert kkt_residuals(qp, x, sol.y)["dual"] > 1e-4
    assert strict >= 10
