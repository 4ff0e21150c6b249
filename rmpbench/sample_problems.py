"""Seeded sample QPs, for the tests and for measuring the methods off the trajectory.

- :func:`rmp_qps`: realistic RMP subproblems (H = I, the PUMA560's 3×6 Jacobian at random
  configurations, bounds of the form of eq. (10)), many with a bound active at the optimum.
- :func:`random_qps`: random feasible problems, n from 3 to 12, general symmetric positive
  definite H, bounds active at the optimum in most.
"""

from __future__ import annotations

import numpy as np

from rmpbench.problem import QP, make_qp
from rmpbench.robots import puma560
from rmpbench.scheme import remark1_nu


def rmp_qps(count: int = 60, seed: int = 0) -> list[QP]:
    """RMP subproblems of the PUMA560 at random configurations (eqs. (10)-(13)).

    θ is drawn inside the joint limits, some near a limit so that ν(θ± − θ) bites; c = λ(θ − θ0)
    with λ = 4; ṙ = J x_f for a random x_f strictly inside the bounds, so every problem is
    feasible, scaled so that ‖ṙ‖ is up to about 0.3 m/s.
    """
    rng = np.random.default_rng(seed)
    robot = puma560()
    nu = remark1_nu(robot)
    out: list[QP] = []
    while len(out) < count:
        theta = rng.uniform(robot.q_min, robot.q_max)
        if rng.random() < 0.5:  # put one joint near a limit
            i = rng.integers(robot.n)
            theta[i] = (
                robot.q_max[i] - rng.uniform(0.0, 0.05)
                if rng.random() < 0.5
                else (robot.q_min[i] + rng.uniform(0.0, 0.05))
            )
        J = robot.jacobian(theta)
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.05:
            continue  # too close to a singular configuration
        lb = np.maximum(robot.qd_min, nu * (robot.q_min - theta))
        ub = np.minimum(robot.qd_max, nu * (robot.q_max - theta))
        x_f = lb + (ub - lb) * rng.uniform(0.05, 0.95, robot.n)
        c = 4.0 * (theta - robot.q0)
        out.append(make_qp(np.eye(robot.n), c, J, J @ x_f, lb, ub))
    return out


def random_qps(count: int = 200, seed: int = 1) -> list[QP]:
    """Random feasible QPs: n ∈ [3, 12], m ∈ [1, n−1], H = AᵀA/n + 0.1 I, a large c."""
    rng = np.random.default_rng(seed)
    out: list[QP] = []
    for _ in range(count):
        n = int(rng.integers(3, 13))
        m = int(rng.integers(1, n))
        A = rng.normal(size=(n, n))
        H = A.T @ A / n + 0.1 * np.eye(n)
        H = 0.5 * (H + H.T)
        J = rng.normal(size=(m, n))
        lb = -rng.uniform(0.2, 1.5, n)
        ub = rng.uniform(0.2, 1.5, n)
        x_f = lb + (ub - lb) * rng.uniform(0.1, 0.9, n)
        c = rng.normal(scale=3.0, size=n)
        out.append(make_qp(H, c, J, J @ x_f, lb, ub))
    return out
