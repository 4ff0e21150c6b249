"""The PLPE form, the block operators and the six (Q, ρ) rules against dense numpy."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.loop import solve_one
from rmpbench.plpe.blocks import (
    FACTOR_OK,
    FACTOR_S_SINGULAR,
    apply_IpM_inv,
    apply_M,
    apply_Minv,
    apply_MT,
    factorize,
    workspace,
)
from rmpbench.plpe.core import residual
from rmpbench.plpe.form import dense_rule, plpe_form
from rmpbench.plpe.kernel import plpe_state
from rmpbench.plpe.linalg import cholesky_inplace, cholesky_solve, invert_inplace
from rmpbench.plpe.methods import METHODS, RULES
from rmpbench.problem import make_qp
from rmpbench.sample_problems import random_qps


def test_form_blocks_are_those_of_eqs_18_19(rmp_problems):
    qp = rmp_problems[0][0]
    f = plpe_form(qp, omega=1e10)
    n, m = qp.n, qp.m
    assert np.array_equal(f.M[:n, :n], qp.H)
    assert np.array_equal(f.M[:n, n:], -qp.J.T)
    assert np.array_equal(f.M[n:, :n], qp.J)
    assert np.array_equal(f.M[n:, n:], np.zeros((m, m)))
    assert np.array_equal(f.q, np.concatenate([qp.c, -qp.rdot]))
    assert np.array_equal(f.lower, np.concatenate([qp.lb, -1e10 * np.ones(m)]))
    assert np.array_equal(f.upper, np.concatenate([qp.ub, 1e10 * np.ones(m)]))


def test_error_vanishes_at_reference_optimum_theorems_1_2(random_problems):
    for qp, ref in zip(*random_problems, strict=True):
        f = plpe_form(qp)
        assert np.linalg.norm(f.error(ref.U)) <= 1e-9 * max(1.0, np.abs(qp.c).max())
        # and not at a perturbed dual: the dual of the reference is the right one
        wrong = ref.U.copy()
        wrong[qp.n] += 1e-3
        assert np.linalg.norm(f.error(wrong)) > 1e-6


def test_cholesky_kernels_match_numpy():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    A = A @ A.T + 0.5 * np.eye(7)
    F = np.zeros((2, 14, 14))
    F[1, :7, :7] = A
    assert cholesky_inplace(F, 1, 7, 1e-14)
    expected = np.linalg.cholesky(A)
    # the factor keeps reciprocal pivots on its diagonal
    assert np.allclose(np.tril(F[1, :7, :7], -1), np.tril(expected, -1), atol=1e-12)
    assert np.allclose(np.diag(F[1, :7, :7]), 1.0 / np.diag(expected), atol=1e-12)
    b = rng.normal(size=9)
    y = np.zeros(9)
    cholesky_solve(F, 1, 7, b, y, 2)
    assert np.allclose(y[2:], np.linalg.solve(A, b[2:]), atol=1e-12)
    invert_inplace(F, 1, 7, np.zeros(7))
    assert np.allclose(F[1, :7, :7], np.linalg.inv(A), atol=1e-10)
    F[0, :3, :3] = 0.0
    assert not cholesky_inplace(F, 0, 3, 1e-12)


def _identity_variants(problems):
    for qp in problems:
        yield qp, False
        yield make_qp(np.eye(qp.n), qp.c, qp.J, qp.rdot, qp.lb, qp.ub), True


def test_block_operators_match_dense_forms():
    for qp, h_identity in _identity_variants(random_qps(30, seed=5)):
        n, m = qp.n, qp.m
        f = plpe_form(qp)
        F, V = workspace(n, m)
        assert factorize(qp.H, qp.J, n, m, F, V[0], 1e-14, h_identity) == FACTOR_OK
        r = np.random.default_rng(n * 10 + m).normal(size=n + m)
        out = np.zeros(n + m)
        tmp = np.zeros(n + m)
        apply_M(qp.H, qp.J, n, m, r, out, h_identity)
        assert np.allclose(out, f.M @ r, atol=1e-12)
        apply_MT(qp.H, qp.J, n, m, r, out, h_identity)
        assert np.allclose(out, f.M.T @ r, atol=1e-12)
        apply_Minv(qp.J, n, m, F, r, out, tmp, h_identity)
        assert np.allclose(out, np.linalg.solve(f.M, r), rtol=1e-8, atol=1e-9)
        apply_IpM_inv(qp.J, n, m, F, r, out, tmp, h_identity)
        assert np.allclose(out, np.linalg.solve(np.eye(n + m) + f.M, r), atol=1e-10)


@pytest.mark.parametrize("method", METHODS)
def test_step_rule_matches_the_paper_literally(method):
    for qp, h_identity in _identity_variants(random_qps(20, seed=7)):
        n, m = qp.n, qp.m
        f = plpe_form(qp)
        F, V = workspace(n, m)
        factorize(qp.H, qp.J, n, m, F, V[0], 1e-14, h_identity)
        U = np.random.default_rng(n + m).normal(size=n + m)
        e = np.zeros(n + m)
        w = np.zeros(n + m)
        ee = residual(qp.H, qp.J, qp.c, qp.rdot, qp.lb, qp.ub, 1e10, U, w, e, h_identity)
        assert np.allclose(e, f.error(U), atol=1e-12)
        d = np.zeros(n + m)
        rho = RULES[method](qp.H, qp.J, n, m, F, e, ee, d, w, np.zeros(n + m), h_identity)
        d_ref, rho_ref = dense_rule(method, f, f.error(U))
        assert rho == pytest.approx(rho_ref, rel=1e-8)
        assert np.allclose(d, d_ref, rtol=1e-7, atol=1e-9)


def test_one_iteration_is_eq_21():
    qp = random_qps(1, seed=11)[0]
    n, m = qp.n, qp.m
    f = plpe_form(qp)
    settings = {"tol": 1e-300, "max_iter": 1, "omega": 1e10, "rcond": 1e-14}
    for method in METHODS:
        U = np.zeros(n + m)
        state = plpe_state(method, n, m, settings, h_identity=False)
        _status, iters = solve_one(state, StepQP(qp.H, qp.c, qp.J, qp.rdot, qp.lb, qp.ub), U)
        d, rho = dense_rule(method, f, f.error(np.zeros(n + m)))
        assert iters == 1
        assert np.allclose(U, -rho * d, atol=1e-10)


def test_rank_deficient_J_is_singular_for_methods_needing_the_inverse():
    H = np.eye(4)
    J = np.array([[1.0, 0.0, 1.0, 0.0], [2.0, 0.0, 2.0, 0.0]])
    F, V = workspace(4, 2)
    assert factorize(H, J, 4, 2, F, V[0], 1e-12, True) == FACTOR_S_SINGULAR
    assert factorize(H, J, 4, 2, F, V[0], 1e-12, False) == FACTOR_S_SINGULAR


def test_the_method_names_of_the_words_are_the_compiled_codes_names():
    """presets and the report read the six names from rmpbench.words; the compiled kernel
    dispatches on their index in rmpbench.plpe.methods: one list, one order."""
    from rmpbench.presets import load_preset
    from rmpbench.words import PLPE_METHODS

    assert METHODS == PLPE_METHODS
    high = load_preset("high")
    for name in PLPE_METHODS:
        assert high.settings_for(name) == high.plpe
    assert high.settings_for("clarabel") != high.plpe
