"""The RMP QP of one control step (paper eqs. (9)-(13), Remark 1).

At step k with joint angles θ_k [rad]:

    H = I,  c = λ(θ_k − θ(0))                                  (4), (11)
    J = 𝒥(θ_k),  rdot = ṙ_d(t_k) + κ(r_d(t_k) − f(θ_k))       (12); κ = 0 in the paper
    ζ⁻ = max(θ̇⁻, ν(θ⁻ − θ_k)),  ζ⁺ = min(θ̇⁺, ν(θ⁺ − θ_k))     (10)

and then θ_{k+1} = θ_k + τ θ̇_k.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.robots.chain import Robot
from rmpbench.robots.kinematics import fk_jacobian


def remark1_nu(robot: Robot) -> float:
    """The smallest ν of Remark 1: max_i (θ̇ᵢ⁺ − θ̇ᵢ⁻)/(θᵢ⁺ − θᵢ⁻) [1/s]."""
    return float(np.max((robot.qd_max - robot.qd_min) / (robot.q_max - robot.q_min)))


@njit(cache=True, inline="always")
def build_step(robot, scheme, theta, r_d, rdot_d, step, pos, work):
    """Fill pos = f(θ) and the QP of the step at θ (step.H is left as it is: I).

    Args:
        robot: a RobotBundle; scheme: a SchemeBundle (λ, ν, κ).
        theta: θ_k [rad] (n,); r_d, rdot_d: r_d(t_k) [m] and ṙ_d(t_k) [m/s] (m,).
        step: a StepQP whose J, c, rdot, lb, ub are written; pos: out, f(θ_k) [m] (m,).
        work: FK scratch (n + 4, 6).
    """
    fk_jacobian(robot.chain, theta, pos, step.J, work)
    lam = scheme.lam
    nu = scheme.nu
    for i in range(theta.shape[0]):
        step.c[i] = lam * (theta[i] - robot.q0[i])
        lo = nu * (robot.q_min[i] - theta[i])
        hi = nu * (robot.q_max[i] - theta[i])
        step.lb[i] = robot.qd_min[i] if robot.qd_min[i] > lo else lo
        step.ub[i] = robot.qd_max[i] if robot.qd_max[i] < hi else hi
    for r in range(pos.shape[0]):
        step.rdot[r] = rdot_d[r] + scheme.kappa * (r_d[r] - pos[r])
