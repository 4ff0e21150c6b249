"""QP validation and the PLPE form, as properties over random problems (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rmpbench.plpe.form import plpe_form
from rmpbench.problem import make_qp


@st.composite
def problems(draw):
    """Random valid problems: n in 1..8, m in 0..n, H = AᵀA + εI, lb ≤ ub."""
    n = draw(st.integers(1, 8))
    m = draw(st.integers(0, n))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    H = A.T @ A + draw(st.floats(1e-3, 10.0)) * np.eye(n)
    lb = -rng.uniform(0.0, 2.0, n)
    ub = lb + rng.uniform(0.0, 3.0, n)
    return {
        "H": 0.5 * (H + H.T),
        "c": rng.normal(size=n),
        "J": rng.normal(size=(m, n)),
        "rdot": rng.normal(size=m),
        "lb": lb,
        "ub": ub,
    }


@settings(max_examples=150, deadline=None)
@given(problems())
def test_valid_problems_are_accepted_and_keep_their_data(data):
    qp = make_qp(**data)
    for name, value in data.items():
        assert np.array_equal(getattr(qp, name), value)
        assert getattr(qp, name).dtype == np.float64 and getattr(qp, name).flags.c_contiguous
    assert qp.n == data["c"].shape[0] and qp.m == data["rdot"].shape[0]


@settings(max_examples=150, deadline=None)
@given(problems())
def test_the_plpe_form_is_eqs_18_19(data):
    qp = make_qp(**data)
    f = plpe_form(qp, omega=7.0)
    n, m = qp.n, qp.m
    U = np.random.default_rng(n * 31 + m).normal(size=n + m)
    # MU = [HU₁ − JᵀU₂; JU₁] and q = [c; −rdot] (eq. (19)), written without M
    expected = np.concatenate([qp.H @ U[:n] - qp.J.T @ U[n:], qp.J @ U[:n]])
    assert np.allclose(f.M @ U, expected, atol=1e-12)
    assert np.array_equal(f.q, np.concatenate([qp.c, -qp.rdot]))
    # the projection onto Ω clips x to [lb, ub] and ς to [−ω, ω] (eq. (18))
    big = 10.0 * np.abs(U).max() + 10.0
    v = np.concatenate([np.full(n, big), np.full(m, -big)])
    assert np.array_equal(f.project(v), np.concatenate([qp.ub, np.full(m, -7.0)]))
    # eᵀMe = e₁ᵀHe₁: the off-diagonal blocks of M cancel (used by the rules of (26), (27))
    assert U @ f.M @ U == pytest.approx(U[:n] @ qp.H @ U[:n], rel=1e-9, abs=1e-9)


INVALID = {
    "H not square": (lambda d: {**d, "H": d["H"][:, :-1]}, "H: shape"),
    "H not symmetric": (
        lambda d: {**d, "H": d["H"] + np.triu(np.ones_like(d["H"]), 1)},
        "H: not symmetric",
    ),
    "H indefinite": (lambda d: {**d, "H": -d["H"]}, "H: not positive definite"),
    "c with NaN": (lambda d: {**d, "c": np.r_[np.nan, d["c"][1:]]}, "c: contains NaN"),
    "c infinite": (lambda d: {**d, "c": np.r_[np.inf, d["c"][1:]]}, "c: contains NaN"),
    "J of the wrong width": (
        lambda d: {**d, "J": np.zeros((d["J"].shape[0], d["J"].shape[1] + 1))},
        "J: has",
    ),
    "rdot of the wrong length": (lambda d: {**d, "rdot": np.r_[d["rdot"], 1.0]}, "rdot: length"),
    "lb of the wrong length": (lambda d: {**d, "lb": d["lb"][:-1]}, "lb: length"),
    "lb above ub": (lambda d: {**d, "lb": d["ub"] + 1.0}, r"lb, ub: lb\[0\]"),
    "a matrix for c": (lambda d: {**d, "c": d["c"][np.newaxis]}, "c: must be a vector"),
}


@settings(max_examples=40, deadline=None)
@given(problems(), st.sampled_from(sorted(INVALID)))
def test_each_kind_of_invalid_problem_raises_naming_the_argument(data, kind):
    spoil, needle = INVALID[kind]
    if kind == "H not symmetric" and data["H"].shape[0] == 1:
        return  # a 1×1 matrix is symmetric
    with pytest.raises(ValueError, match=needle):
        make_qp(**spoil(data))


@settings(max_examples=30, deadline=None)
@given(problems())
def test_more_equality_rows_than_variables_is_rejected(data):
    n = data["c"].shape[0]
    with pytest.raises(ValueError, match=f"J: has m = {n + 1} rows"):
        make_qp(**{**data, "J": np.ones((n + 1, n)), "rdot": np.ones(n + 1)})
