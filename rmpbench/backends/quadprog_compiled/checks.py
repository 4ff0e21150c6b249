"""The check of quadprog's qpgen2_ against the meaning the adapter gives its arguments: a
sanity QP of known answer solved from H and from R⁻¹, and an infeasible one (Python, through
the compiled call). None when it passes, else what qpgen2_ gave."""

from __future__ import annotations

import math

import numpy as np

from rmpbench.backends.c_library import Library
from rmpbench.backends.quadprog_compiled.qpgen2 import SYMBOL, raw_solve

#: The sanity QP: min ½(4x₁² + x₂²) − 8x₁ s.t. x₁ + x₂ = 1, −x₁ ≥ −0.75.
_SANITY_G = np.diag([4.0, 1.0])
_SANITY_RINV = np.diag([0.5, 1.0])
_SANITY_A = np.array([8.0, 0.0])
_SANITY_C = np.array([[1.0, -1.0], [1.0, 0.0]])
_SANITY_B = np.array([1.0, -0.75])
_SANITY_X = np.array([0.75, 0.25])
_SANITY_LAGR = np.array([0.25, 5.25])
_SANITY_OBJ = -4.84375


def check_routine(lib: Library) -> str | None:
    """None when qpgen2_ of ``lib`` solves the sanity QP (from H and from R⁻¹) to its known
    answer and finds an infeasible one infeasible, else what it gave."""
    address = lib.address[SYMBOL]
    if not address:
        return f"{SYMBOL} has address 0"
    for fac, G in ((0, _SANITY_G), (1, _SANITY_RINV)):
        code, x, lagr, obj, _ = raw_solve(address, G, _SANITY_A, _SANITY_C, _SANITY_B, 1, fac=fac)
        ok = (
            code == 0
            and np.allclose(x, _SANITY_X, rtol=0, atol=1e-12)
            and np.allclose(lagr, _SANITY_LAGR, rtol=0, atol=1e-12)
            and math.isclose(obj, _SANITY_OBJ, rel_tol=0, abs_tol=1e-12)
        )
        if not ok:
            return (
                f"{SYMBOL} (factorized={fac}) gave code {code}, x = {x}, λ = {lagr}, obj = {obj}"
                f" on a QP whose answer is x = {_SANITY_X}, λ = {_SANITY_LAGR}, obj = {_SANITY_OBJ}"
            )
    # x₁ + x₂ = 5 with x ≤ 1: no solution, return value 1
    C = np.array([[1.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    code, *_ = raw_solve(address, np.eye(2), np.zeros(2), C, np.array([5.0, -1.0, -1.0]), 1)
    if code != 1:
        return f"{SYMBOL} returned {code}, not 1, on an infeasible QP"
    return None
