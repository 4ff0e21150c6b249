"""Argument bundles of the compiled tier: named tuples that numba passes as one argument.

- :data:`RobotBundle`: the chain and its limits (eqs. (7)-(8)) and θ(0);
- :class:`SchemeBundle`: the scheme's coefficients λ, ν, κ, the control step τ and the
  task's QP class (equality rows, or the cost form's weight W and damping);
- :data:`StepQP`: the preallocated QP of one control step (paper eqs. (11)-(13)), in the
  field names of :class:`rmpbench.problem.QP`;
- :class:`LoopOutput`: what a closed loop records per step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rmpbench.problem import QP_FIELDS, qp_zeros
from rmpbench.robots.chain import JOINT_ARRAYS
from rmpbench.robots.kinematics import Chain

#: A robot as compiled code reads it: the DH chain and task axes (``chain``), then the robot's
#: :data:`rmpbench.robots.chain.JOINT_ARRAYS` (joint and joint-velocity limits, θ(0)).
RobotBundle = NamedTuple(
    "RobotBundle", [("chain", Chain), *((name, np.ndarray) for name in JOINT_ARRAYS)]
)


class SchemeBundle(NamedTuple):
    """The RMP scheme's coefficients.

    Attributes:
        lam: drift-free coefficient λ (eq. (4)).
        nu: ν of eq. (9) [1/s].
        kappa: position feedback gain κ [1/s] (0 in the paper).
        tau: control step τ [s].
        cost: the task as a weighted least-squares cost (m = 0 equality rows,
            :mod:`rmpbench.task`), else as m equality rows (the paper's).
        weight: W per task axis (m,) (cost form; ones otherwise).
        damping: H = JᵀWJ + damping·I (cost form; 0 otherwise).
    """

    lam: float
    nu: float
    kappa: float
    tau: float
    cost: bool
    weight: np.ndarray
    damping: float


#: min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub, as preallocated float64 arrays: a named tuple
#: of :data:`rmpbench.problem.QP_FIELDS`, in that order.
StepQP = NamedTuple("StepQP", [(name, np.ndarray) for name in QP_FIELDS])


class LoopOutput(NamedTuple):
    """Per-step records of a closed loop of N steps (n joints, m task rows).

    Attributes:
        theta: θ_k [rad] (N+1, n); theta_dot: θ̇_k [rad/s] (N, n), 0 on unsolved steps.
        r_actual: f(θ_k) [m] (N+1, m).
        status: Status value per step (N,); iterations: per step (N,), −1 where unknown.
        step_ns: solve time per step [ns] (N,), −1 where not recorded.
    """

    theta: np.ndarray
    theta_dot: np.ndarray
    r_actual: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    step_ns: np.ndarray


class LoopWork(NamedTuple):
    """Scratch of the closed loop, allocated by the caller (see closed_loop for why).

    Attributes:
        qp: the step's QP; pos: f(θ_k) [m] (m,); fk: FK scratch (n + 4, 6).
        jac: the task Jacobian (m, n): qp.J itself in the equality form, its own array in
            the cost form (whose qp.J has no rows).
        U, U_good: the current and the last solved [x; ς] (n + m_eq,), m_eq the QP's
            equality rows (m, or 0 in the cost form).
        theta, r, rdot: θ_k, r_d(t_k), ṙ_d(t_k) copied in (cheaper than row views).
        timespec: (2,) int64 for the clock.
    """

    qp: StepQP
    pos: np.ndarray
    fk: np.ndarray
    jac: np.ndarray
    U: np.ndarray
    U_good: np.ndarray
    theta: np.ndarray
    r: np.ndarray
    rdot: np.ndarray
    timespec: np.ndarray


def loop_work(n: int, m: int, m_eq: int | None = None) -> LoopWork:
    """Zeroed scratch for a closed loop of n joints, m task rows and m_eq equality rows
    (None: m, the equality form; 0: the cost form)."""
    qp, jac = step_buffers(n, m, m if m_eq is None else m_eq)
    return LoopWork(
        qp=qp,
        pos=np.zeros(m),
        fk=np.zeros((n + 4, 6)),
        jac=jac,
        U=np.zeros(n + qp.J.shape[0]),
        U_good=np.zeros(n + qp.J.shape[0]),
        theta=np.zeros(n),
        r=np.zeros(m),
        rdot=np.zeros(m),
        timespec=np.zeros(2, dtype=np.int64),
    )


def robot_bundle(robot) -> RobotBundle:
    """The bundle of a :class:`rmpbench.robots.Robot`."""
    return RobotBundle(robot.chain(), *(getattr(robot, name) for name in JOINT_ARRAYS))


def scheme_bundle(scenario) -> SchemeBundle:
    """The bundle of a :class:`rmpbench.scenario.Scenario`'s coefficients and task form."""
    task = scenario.task
    return SchemeBundle(
        lam=float(scenario.lam),
        nu=float(scenario.nu),
        kappa=float(scenario.kappa),
        tau=float(scenario.tau),
        cost=bool(task.cost),
        weight=task.weights(scenario.robot.m),
        damping=float(task.damping),
    )


def step_buffers(n: int, m: int, m_eq: int) -> tuple[StepQP, np.ndarray]:
    """A zeroed StepQP of m_eq equality rows and the task Jacobian (m, n) that
    :func:`rmpbench.scheme.build_step` writes: the StepQP's J itself when m_eq = m (the
    equality form), its own array when m_eq = 0 (the cost form)."""
    if m_eq not in (0, m):
        raise ValueError(f"m_eq: must be 0 (cost form) or m = {m} (equality form), got {m_eq}")
    qp = step_qp(n, m_eq)
    return qp, qp.J if m_eq == m else np.zeros((m, n))


def step_qp(n: int, m: int) -> StepQP:
    """A zeroed StepQP for n joints and m equality rows, with H = I (eq. (11))."""
    return StepQP(**qp_zeros(n, m))


def loop_output(N: int, n: int, m: int) -> LoopOutput:
    """Zeroed records for a closed loop of N steps."""
    return LoopOutput(
        theta=np.zeros((N + 1, n)),
        theta_dot=np.zeros((N, n)),
        r_actual=np.zeros((N + 1, m)),
        status=np.zeros(N, dtype=np.int64),
        iterations=np.full(N, -1, dtype=np.int64),
        step_ns=np.full(N, -1, dtype=np.int64),
    )
