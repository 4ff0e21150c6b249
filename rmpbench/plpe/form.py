"""The LVI/PLPE form of the QP as dense numpy arrays (Theorems 1-2, eqs. (17)-(20)).

This is the readable, dense statement of the problem the compiled core solves; tests and the
analysis use it to check the core and the paper's claims, the hot path never does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpbench.problem import QP


@dataclass(frozen=True)
class PLPEForm:
    """M, q and the box Ω = {U⁻ ≤ U ≤ U⁺} of eqs. (18)-(19).

    Attributes:
        M: [[H, −Jᵀ], [J, 0]], (n+m)×(n+m).
        q: [c; −rdot], (n+m,).
        lower: U⁻ = [lb; −ω1].
        upper: U⁺ = [ub; ω1].
    """

    M: np.ndarray
    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def project(self, v: np.ndarray) -> np.ndarray:
        """P_Ω(v), the piecewise-linear projection onto the box (Theorem 2)."""
        return np.clip(v, self.lower, self.upper)

    def error(self, U: np.ndarray) -> np.ndarray:
        """e(U) = U − P_Ω(U − (MU + q)) (eq. (29)); zero exactly at a solution of (20)."""
        return U - self.project(U - (self.M @ U + self.q))


def plpe_form(qp: QP, omega: float = 1e10) -> PLPEForm:
    """Build the PLPE form of ``qp`` with ω replacing +∞ on the dual box (eq. (18))."""
    n, m = qp.n, qp.m
    M = np.zeros((n + m, n + m))
    M[:n, :n] = qp.H
    M[:n, n:] = -qp.J.T
    M[n:, :n] = qp.J
    q = np.concatenate([qp.c, -qp.rdot])
    lower = np.concatenate([qp.lb, np.full(m, -omega)])
    upper = np.concatenate([qp.ub, np.full(m, omega)])
    return PLPEForm(M=M, q=q, lower=lower, upper=upper)


def dense_rule(name: str, form: PLPEForm, e: np.ndarray) -> tuple[np.ndarray, float]:
    """(Q e, ρ) of method ``name`` computed literally with dense matrices (eqs. (22)-(27))."""
    M = form.M
    eye = np.eye(M.shape[0])
    ee = float(e @ e)
    if name == "94LVI":
        return e, ee / float(e @ (eye + M) @ e)
    if name == "M4":
        return np.linalg.solve(eye + M, e), 1.0
    if name == "M5":
        return M.T @ e, ee / float(e @ M @ (eye + M.T) @ e)
    Minv = np.linalg.inv(M)
    if name == "E47":
        return Minv @ e, ee / float(e @ (eye + Minv) @ e)
    if name == "M3":
        v = (eye + Minv) @ e
        return v, ee / float(v @ (eye + Minv) @ v)
    if name == "M6":
        return (eye + Minv) @ e, ee / float(e @ M @ (eye + M.T) @ e)
    raise ValueError(f"method: unknown PLPE method {name!r}")
