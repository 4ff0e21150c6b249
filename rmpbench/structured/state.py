"""The state of dual-newton: its settings and every buffer its kernel writes.

One state class, :class:`DualNewtonState`, for either Hessian (see
:mod:`rmpbench.structured.newton`):

- H = I (the RMP scheme, eq. (11)): ``read_h`` False, and the kernel never reads H;
- any diagonal H > 0: ``read_h`` True, and the kernel reads H's diagonal from each QP and
  answers NOT_APPLICABLE, touching nothing, when H has an entry off its diagonal.

(A flag read once per solve, not a second class: numba compiles a loop once per state
class, and dual-newton's kernel is a large compilation.)

:func:`make_state` refuses a dense H with :class:`NotApplicable` before anything is solved.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from rmpbench.compiled.kernels import INFO_SIZE
from rmpbench.errors import InvalidProblem, NotApplicable
from rmpbench.settings import SettingSpec

NAME = "dual-newton"

#: What dual-newton takes (a preset section [backends.dual-newton]).
DUAL_NEWTON_SPEC: dict[str, SettingSpec] = {
    "max_steps": SettingSpec(int, 1, doc="Newton steps per solve, then status max_iter"),
    "rounding": SettingSpec(
        float,
        0.0,
        strict=True,
        doc="F(y) counts as vanished at |F_r| ≤ rounding·(|rdot_r| + Σ|J_rj x_j|); "
        "a Farkas margin counts above rounding × its scale",
    ),
    "rcond": SettingSpec(
        float, 0.0, strict=True, doc="pivot ratio under which J D H⁻¹ Jᵀ counts as singular"
    ),
    "regularization": SettingSpec(
        float,
        0.0,
        strict=True,
        doc="where J D H⁻¹ Jᵀ is singular, the bounded variables count with this weight δ",
    ),
    "armijo": SettingSpec(
        float,
        0.0,
        strict=True,
        doc="a full Newton step is kept when it raises the dual by ≥ armijo × its slope; "
        "else the exact line search runs",
    ),
}

#: Slots of ``state.counts`` (cumulative over the state's solves; the study reads them).
COUNT_SOLVES = 0
COUNT_STEPS = 1
COUNT_LINE_SEARCHES = 2
COUNT_REGULARIZED = 3
COUNT_SOLVED = 4
COUNT_INFEASIBLE = 5
COUNT_OTHER = 6
N_COUNTS = 7

#: Slots of ``state.info`` beyond the contract's residual [0] and solve time [1].
INFO_LINE_SEARCHES = 2
INFO_REGULARIZED = 3


class DualNewtonState(NamedTuple):
    """Settings and workspace of dual-newton for n variables and m equality rows.

    Attributes:
        max_steps, rounding, rcond, regularization, armijo: the settings (DUAL_NEWTON_SPEC).
        warm: start from the multipliers in U (else from y = 0 at every solve).
        read_h: read H's diagonal from each QP into h and hinv (else H = I: h = hinv = 1).
        h, hinv: the diagonal of H and its reciprocal (n,).
        Y (2, m), A (2, n), X (2, n), F (2, m): two evaluation buffers (current and trial)
            of y, a = Jᵀy − c, x(y) = clip(H⁻¹a, lb, ub) and F(y) = J x(y) − rdot.
        M (1, m, m): the Newton matrix J D H⁻¹ Jᵀ and its Cholesky factor.
        delta (m,): the Newton direction; w (n,): Jᵀ·delta; breaks (2n,): line-search
            breakpoints.
        certificate (m+1,): after INFEASIBLE, a vector d with dᵀrdot > max over the box of
            dᵀJx (a Farkas certificate, ‖d‖∞ = 1), then that margin relative to its scale.
        counts (N_COUNTS,) int64: solves, Newton steps, line searches, regularized steps,
            solved, infeasible, other, summed over every solve of this state.
        info: [‖F‖ relative at exit, NaN (no own clock), line searches, regularized steps].
    """

    max_steps: int
    rounding: float
    rcond: float
    regularization: float
    armijo: float
    warm: bool
    read_h: bool
    h: np.ndarray
    hinv: np.ndarray
    Y: np.ndarray
    A: np.ndarray
    X: np.ndarray
    F: np.ndarray
    size: np.ndarray
    perm: np.ndarray
    zm: np.ndarray
    M: np.ndarray
    delta: np.ndarray
    w: np.ndarray
    breaks: np.ndarray
    certificate: np.ndarray
    counts: np.ndarray
    info: np.ndarray


def diagonal_of(H: np.ndarray | None, n: int) -> np.ndarray | None:
    """H's diagonal (n,) when H is diagonal with positive entries, None for H = None (I).

    Raises:
        NotApplicable: H has a nonzero entry off its diagonal (dense H).
        ValueError: H is not (n, n), or its diagonal is not finite and positive.
    """
    if H is None:
        return None
    H = np.asarray(H, dtype=np.float64)
    if H.shape != (n, n):
        raise InvalidProblem(f"{NAME}: H must be ({n}, {n}), got {H.shape}")
    d = np.diag(H).copy()
    if np.count_nonzero(H - np.diag(d)):
        raise NotApplicable(
            f"{NAME}: H is not diagonal; the method needs a diagonal H > 0 "
            "(not applicable to a dense H)"
        )
    if not (np.all(np.isfinite(d)) and np.all(d > 0.0)):
        raise InvalidProblem(f"{NAME}: H's diagonal must be finite and positive")
    return d


def make_state(
    n: int,
    m: int,
    settings: dict[str, Any],
    H: np.ndarray | None = None,
    warm: bool = True,
) -> DualNewtonState:
    """A state for n variables and m equality rows under ``settings`` (all of the spec).

    Args:
        H: the Hessian, diagonal and positive; None for H = I (the RMP scheme).
        warm: start each solve from the multipliers of U (else from y = 0).

    Raises:
        NotApplicable: a dense H (before anything is solved).
        ValueError: bad sizes, a missing setting, or a diagonal that is not positive.
    """
    n, m = int(n), int(m)
    if n < 1 or m < 0:
        raise InvalidProblem(f"{NAME}: need n ≥ 1 and m ≥ 0, got n = {n}, m = {m}")
    missing = sorted(set(DUAL_NEWTON_SPEC) - set(settings))
    if missing:
        raise ValueError(f"{NAME}: missing setting(s) {missing} (see [backends.{NAME}])")
    d = diagonal_of(H, n)
    h = np.ones(n) if d is None else d
    return DualNewtonState(
        max_steps=int(settings["max_steps"]),
        rounding=float(settings["rounding"]),
        rcond=float(settings["rcond"]),
        regularization=float(settings["regularization"]),
        armijo=float(settings["armijo"]),
        warm=bool(warm),
        read_h=d is not None,
        h=h,
        hinv=1.0 / h,
        Y=np.zeros((2, m)),
        A=np.zeros((2, n)),
        X=np.zeros((2, n)),
        F=np.zeros((2, m)),
        size=np.zeros(n),
        perm=np.zeros(m, dtype=np.int64),
        zm=np.zeros(m),
        M=np.zeros((m, m)),
        delta=np.zeros(m),
        w=np.zeros(n),
        breaks=np.zeros(2 * n),
        certificate=np.full(m + 1, np.nan),
        counts=np.zeros(N_COUNTS, dtype=np.int64),
        info=np.full(INFO_SIZE, np.nan),
    )
