"""The QP of one control step and the answer a solver gives.

Every solver in rmpbench solves the same problem (paper eqs. (11)-(13) in general form)::

    minimise    ½ xᵀ H x + cᵀ x
    subject to  J x = rdot,   lb ≤ x ≤ ub

with H (n×n) symmetric positive definite and J (m×n), m ≤ n. For the paper's RMP scheme
H = I, c = λ(θ − θ(0)), x = θ̇ [rad/s], rdot = ṙ [m/s], lb = ζ⁻ and ub = ζ⁺ (eq. (10)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from rmpbench.errors import InvalidProblem, RmpbenchError
from rmpbench.status import Status

#: Relative tolerance on ‖H − Hᵀ‖ when checking symmetry.
_SYMMETRY_RTOL = 1e-10


#: The names of the QP's six arrays, in the order in which every solver interface, compiled
#: kernel, stream and file takes them: H (n×n), c (n,), J (m×n), rdot (m,), lb (n,), ub (n,).
#: Their meaning and units are :class:`QP`'s. The named tuples of a QP (:class:`QP`,
#: :class:`rmpbench.compiled.bundles.StepQP`) are built from it, so that their fields and
#: their order are the same (numba types a named tuple by them; ``QP(*step)`` relies on it).
QP_FIELDS: tuple[str, ...] = ("H", "c", "J", "rdot", "lb", "ub")


def qp_shapes(n: int, m: int) -> dict[str, tuple[int, ...]]:
    """The shape of each of :data:`QP_FIELDS` for n variables and m equality rows."""
    return dict(zip(QP_FIELDS, ((n, n), (n,), (m, n), (m,), (n,), (n,)), strict=True))


def qp_zeros(n: int, m: int) -> dict[str, np.ndarray]:
    """Fresh float64 arrays of :data:`QP_FIELDS`, by name, for n variables and m equality
    rows: H = I (eq. (11)), the others zero; the keywords of a QP named tuple."""
    arrays = {name: np.zeros(shape) for name, shape in qp_shapes(n, m).items()}
    arrays["H"] = np.eye(n)
    return arrays


class QP(NamedTuple("QPArrays", [(name, np.ndarray) for name in QP_FIELDS])):
    """A validated problem (made by :func:`make_qp`): all arrays float64, C-contiguous, finite
    and of consistent shape; a named tuple of :data:`QP_FIELDS`.

    Attributes:
        H: Hessian (n×n), symmetric positive definite; I for the RMP scheme (eq. (11)).
        c: linear cost (n,); λ(θ − θ(0)) [rad/s] for the RMP scheme (eq. (4)).
        J: equality matrix (m×n); the position Jacobian 𝒥(θ) [m/rad] (eq. (12)).
        rdot: equality right-hand side (m,); the end-effector velocity ṙ [m/s] (eq. (12)).
        lb: lower bound ζ⁻ on x (n,) [rad/s] (eq. (10)).
        ub: upper bound ζ⁺ on x (n,) [rad/s] (eq. (10)).
    """

    __slots__ = ()

    @property
    def n(self) -> int:
        """Number of variables (joints)."""
        return self.H.shape[0]

    @property
    def m(self) -> int:
        """Number of equality constraints (task dimensions)."""
        return self.J.shape[0]

    def objective(self, x: np.ndarray) -> float:
        """½ xᵀHx + cᵀx."""
        return float(0.5 * x @ self.H @ x + self.c @ x)

    def equality_residual(self, x: np.ndarray) -> float:
        """‖Jx − rdot‖∞."""
        return float(np.max(np.abs(self.J @ x - self.rdot), initial=0.0))

    def bound_violation(self, x: np.ndarray) -> float:
        """Worst violation of lb ≤ x ≤ ub (0 when x is inside the box)."""
        return float(max(np.max(self.lb - x, initial=0.0), np.max(x - self.ub, initial=0.0), 0.0))


def _as_array(name: str, value: object, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
        raise InvalidProblem(f"{name}: cannot be read as a float array ({exc})") from None
    if arr.ndim != ndim:
        kind = "a vector" if ndim == 1 else "a matrix"
        raise InvalidProblem(f"{name}: must be {kind} ({ndim}-D), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidProblem(f"{name}: contains NaN or infinite entries")
    return arr


def make_qp(H, c, J, rdot, lb, ub) -> QP:
    """Validate the six arrays of the problem and return a :class:`QP`.

    Raises:
        ValueError: naming the argument and what is wrong with it (shape, non-finite entries,
            asymmetric or indefinite H, m > n, lb > ub).
    """
    H = _as_array("H", H, 2)
    c = _as_array("c", c, 1)
    J = _as_array("J", J, 2)
    rdot = _as_array("rdot", rdot, 1)
    lb = _as_array("lb", lb, 1)
    ub = _as_array("ub", ub, 1)
    n = c.shape[0]
    if n == 0:
        raise InvalidProblem("c: the problem has no variables")
    if H.shape != (n, n):
        raise InvalidProblem(
            f"H: shape {H.shape} does not match c of length {n} (expected ({n}, {n}))"
        )
    if J.shape[1] != n:
        raise InvalidProblem(f"J: has {J.shape[1]} columns, expected n = {n} (the length of c)")
    m = J.shape[0]
    if m > n:
        raise InvalidProblem(f"J: has m = {m} rows, more than n = {n} columns")
    if rdot.shape != (m,):
        raise InvalidProblem(f"rdot: length {rdot.shape[0]} does not match J's {m} rows")
    if lb.shape != (n,):
        raise InvalidProblem(f"lb: length {lb.shape[0]} does not match n = {n}")
    if ub.shape != (n,):
        raise InvalidProblem(f"ub: length {ub.shape[0]} does not match n = {n}")
    scale = max(1.0, float(np.max(np.abs(H))))
    if np.max(np.abs(H - H.T)) > _SYMMETRY_RTOL * scale:
        raise InvalidProblem(f"H: not symmetric (max |H - Hᵀ| = {np.max(np.abs(H - H.T)):.3g})")
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        raise InvalidProblem("H: not positive definite (Cholesky factorisation failed)") from None
    bad = np.flatnonzero(lb > ub)
    if bad.size:
        i = int(bad[0])
        raise InvalidProblem(f"lb, ub: lb[{i}] = {lb[i]:.6g} > ub[{i}] = {ub[i]:.6g}")
    return QP(H=H, c=c, J=J, rdot=rdot, lb=lb, ub=ub)


class SolverContractError(RmpbenchError, TypeError):
    """A solver broke the solver interface (e.g. returned an unknown status): an error of
    the solver's code, raised to its author rather than recorded as a failed solve."""


@dataclass
class Solution:
    """What one solver returned for one problem.

    Attributes:
        solver: registry name of the solver.
        status: a :class:`rmpbench.status.Status`.
        x: primal solution θ̇ [rad/s] (n,), or None when the solver gave nothing.
        dual: equality multiplier ς (m,) with the paper's sign, Hx + c = Jᵀς + ℘⁻ − ℘⁺ (eq. (15)).
        message: human-readable detail (why it failed, what the backend said).
        iterations: iterations used, where the solver reports them (else None).
        wall_time: wall time of the solver call [s], wrapper included.
        build_time: time to build the solver's own problem [s], where known.
        solve_time: time inside the solver [s], where known; excludes wrapper overhead when
            ``clock`` is "solver".
        clock: whose clock ``solve_time`` is (:class:`rmpbench.words.Clock`: "solver", the
            solver's own timer; "wrapper", a timer around its call), None without a time.
        U: final PLPE vector [x; ς] (n+m,), usable as the next warm start.
        residual: the method's own stopping quantity (‖e(U)‖₂ for PLPE methods), where known.
        extras: further detail, e.g. the scaled KKT residuals of the optimality check.
    """

    solver: str
    status: Status
    x: np.ndarray | None = None
    dual: np.ndarray | None = None
    message: str = ""
    iterations: int | None = None
    wall_time: float = float("nan")
    build_time: float | None = None
    solve_time: float | None = None
    U: np.ndarray | None = None
    residual: float | None = None
    extras: dict = field(default_factory=dict)
    clock: str | None = None

    def __post_init__(self) -> None:
        try:
            self.status = Status.parse(self.status)
        except ValueError as exc:
            raise SolverContractError(f"solver {self.solver!r} returned {exc}") from None

    @property
    def solved(self) -> bool:
        """True when the status is SOLVED."""
        return self.status == Status.SOLVED
