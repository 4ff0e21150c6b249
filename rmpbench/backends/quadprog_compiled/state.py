"""The state of quadprog-compiled: qpgen2_'s workspace for one problem size, the factor R⁻¹
of the state's fixed H, and the codes the kernel leaves in ``info`` (and their messages)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpbench.backends.quadprog_compiled.qpgen2 import inverse_factor, workspace
from rmpbench.compiled.kernels import INFO_SIZE
from rmpbench.errors import InvalidProblem
from rmpbench.status import Status

#: info[INFO_CODE]: qpgen2_'s return value, or one of the codes below.
INFO_CODE = 2
#: info[INFO_DROPS]: iter[1], how often a constraint left the active set.
INFO_DROPS = 3
#: Codes of a solve that never reached (or came back from) qpgen2_ usefully.
CODE_NOT_CALLED = -1
CODE_SIZE_MISMATCH = -2
CODE_NOT_FINITE = -3


class QuadprogState(NamedTuple):
    """qpgen2_'s workspace for problems of n variables and m equality rows (q = m + 2n).

    Attributes:
        address: address of qpgen2_ in the loaded quadprog extension module.
        n, m: problem size the state is for.
        warm: pass R⁻¹ (factorized = 1) when the QP's H is ``H0``, else H (factorized = 0).
        H0: the fixed H (n, n) the factor is for (I in the RMP scheme).
        Rinv: R⁻¹ of H0 = RᵀR, column-major, flattened (n*n,).
        G: qpgen2_'s G (n*n,), overwritten by each solve.
        a: av = −c (n,) [rad/s in the RMP scheme]; C: constraint normals (q, n), rows
            [J; I; −I] (the ±I rows are set once: qpgen2_ only reads C); b: bv =
            [rdot; lb; −ub] (q,) [m/s; rad/s; rad/s].
        x: xv, the answer x (n,) [rad/s]; lagr: λ (q,), λ[:m] = ς; obj: (1,) objective;
            iact: (q,) int32, 1-based active constraints; nact: (1,) int32; iters: (2,)
            int32, iter[0] outer passes (constraint additions + 1), iter[1] drops;
            work: (work_length(n, q),).
        info: info[INFO_CODE] = qpgen2_'s return value (or a CODE_*), info[INFO_DROPS] =
            iter[1]; no residual, no internal clock (NaN).
    """

    address: int
    n: int
    m: int
    warm: bool
    H0: np.ndarray
    Rinv: np.ndarray
    G: np.ndarray
    a: np.ndarray
    C: np.ndarray
    b: np.ndarray
    x: np.ndarray
    lagr: np.ndarray
    obj: np.ndarray
    iact: np.ndarray
    nact: np.ndarray
    iters: np.ndarray
    work: np.ndarray
    info: np.ndarray


def quadprog_state(
    address: int, n: int, m: int, *, H: np.ndarray | None = None, warm: bool = True
) -> QuadprogState:
    """A state for problems of n variables, m equality rows and the fixed H (None: I)."""
    if n < 1 or m < 0:
        raise InvalidProblem(f"n, m: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
    q = m + 2 * n
    if H is None:
        H0 = np.eye(n)
        Rinv = np.eye(n)
    else:
        H0 = np.array(H, dtype=np.float64, order="C")
        if H0.shape != (n, n):
            raise InvalidProblem(f"H: shape {H0.shape}, expected ({n}, {n})")
        Rinv = inverse_factor(address, H0) if warm else np.eye(n)
    C = np.zeros((q, n))
    C[m : m + n] = np.eye(n)
    C[m + n :] = -np.eye(n)
    return QuadprogState(
        address=int(address),
        n=int(n),
        m=int(m),
        warm=bool(warm),
        H0=H0,
        Rinv=Rinv.ravel(order="F").copy(),
        C=C,
        b=np.zeros(q),
        info=np.full(INFO_SIZE, np.nan),
        **workspace(n, q),
    )


_MESSAGES = {
    0: "qpgen2_ returned 0: solution found",
    1: "qpgen2_ returned 1: constraints inconsistent, no solution",
    2: "qpgen2_ returned 2: matrix G not positive definite",
    CODE_NOT_CALLED: "qpgen2_ was not called",
    CODE_SIZE_MISMATCH: "the problem's size differs from the state's",
    CODE_NOT_FINITE: "qpgen2_ returned 0 with a non-finite x or λ",
}


def describe(status: Status, iterations: int, info: np.ndarray) -> str:
    """The message of an answer: qpgen2_'s return value, iterations and active-set drops."""
    code = int(info[INFO_CODE]) if np.isfinite(info[INFO_CODE]) else CODE_NOT_CALLED
    text = _MESSAGES.get(code, f"qpgen2_ returned {code}: unknown code")
    if iterations >= 0:
        drops = int(info[INFO_DROPS]) if np.isfinite(info[INFO_DROPS]) else -1
        text += f" ({iterations} iterations, {drops} drops)"
    return text
