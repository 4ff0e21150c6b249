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
def build_step(
    dh,
    modified,
    base,
    axes,
    q_min,
    q_max,
    qd_min,
    qd_max,
    theta,
    theta0,
    r_d,
    rdot_d,
    lam,
    nu,
    kappa,
    pos,
    J,
    c,
    rdot,
    lb,
    ub,
    work,
):
    """Fill pos = f(θ), J, c, rdot, lb, ub of the step-k QP at θ (all outputs preallocated)."""
    fk_jacobian(dh, modified, base, theta, axes, pos, J, work)
    n = theta.shape[0]
    for i in range(n):
        c[i] = lam * (theta[i] - theta0[i])
        lo = nu * (q_min[i] - theta[i])
        hi = nu * (q_max[i] - theta[i])
        lb[i] = qd_min[i] if qd_min[i] > lo else lo
        ub[i] = qd_max[i] if qd_max[i] < hi else hi
    for r in range(axes.shape[0]):
        rdot[r] = rdot_d[r] + kappa * (r_d[r] - pos[r])
