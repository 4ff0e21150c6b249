"""The RMP QP of one control step (paper eqs. (9)-(13), Remark 1).

At step k with joint angles θ_k [rad]:

    H = I,  c = λ(θ_k − θ(0))                                  (4), (11)
    J = 𝒥(θ_k),  rdot = ṙ_d(t_k) + κ(r_d(t_k) − f(θ_k))       (12); κ = 0 in the paper
    ζ⁻ = max(θ̇⁻, ν(θ⁻ − θ_k)),  ζ⁺ = min(θ̇⁺, ν(θ⁺ − θ_k))     (10)

and then θ_{k+1} = θ_k + τ θ̇_k.

In the cost form (:mod:`rmpbench.task`) the task is a weighted least-squares cost instead
of the equality rows: with 𝒥 and ṙ as above,

    H = 𝒥ᵀW𝒥 + damping·I,  c = −𝒥ᵀWṙ + λ(θ_k − θ(0)),  no equality rows (m = 0),

and the same bounds (10).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.robots.chain import Robot
from rmpbench.robots.kinematics import fk_jacobian


def remark1_nu(robot: Robot) -> float:
    """The smallest ν of Remark 1: max_i (θ̇ᵢ⁺ − θ̇ᵢ⁻)/(θᵢ⁺ − θᵢ⁻) [1/s]."""
    return float(np.max((robot.qd_max - robot.qd_min) / (robot.q_max - robot.q_min)))


@njit(cache=True, forceinline=True, _nrt=False)
def _cost_terms(scheme, jac, r_d, rdot_d, pos, step):
    """The cost form's H = 𝒥ᵀW𝒥 + damping·I and c −= 𝒥ᵀWṙ, ṙ = ṙ_d + κ(r_d − f(θ))."""
    n = jac.shape[1]
    W = scheme.weight
    for r in range(pos.shape[0]):
        wv = W[r] * (rdot_d[r] + scheme.kappa * (r_d[r] - pos[r]))
        for i in range(n):
            step.c[i] -= jac[r, i] * wv
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for r in range(pos.shape[0]):
                s += W[r] * jac[r, i] * jac[r, j]
            if i == j:
                s += scheme.damping
            step.H[i, j] = s
            step.H[j, i] = s


@njit(cache=True, forceinline=True, _nrt=False)
def build_step(robot, scheme, theta, r_d, rdot_d, step, pos, work, jac):
    """Fill pos = f(θ) and the QP of the step at θ (equality form: step.H is left as it
    is, I; cost form: H and c of the weighted least-squares task, no equality rows).

    Args:
        robot: a RobotBundle; scheme: a SchemeBundle (λ, ν, κ, the task form).
        theta: θ_k [rad] (n,); r_d, rdot_d: r_d(t_k) [m] and ṙ_d(t_k) [m/s] (m,).
        step: a StepQP whose H (cost form), J, c, rdot, lb, ub are written; pos: out,
            f(θ_k) [m] (m,).
        work: FK scratch (n + 4, 6).
        jac: out, the task Jacobian 𝒥(θ_k) (m, n): step.J itself in the equality form
            (see :func:`rmpbench.compiled.bundles.step_buffers`).
    """
    fk_jacobian(robot.chain, theta, pos, jac, work)
    lam = scheme.lam
    nu = scheme.nu
    for i in range(theta.shape[0]):
        step.c[i] = lam * (theta[i] - robot.q0[i])
        lo = nu * (robot.q_min[i] - theta[i])
        hi = nu * (robot.q_max[i] - theta[i])
        step.lb[i] = robot.qd_min[i] if robot.qd_min[i] > lo else lo
        step.ub[i] = robot.qd_max[i] if robot.qd_max[i] < hi else hi
    if scheme.cost:
        _cost_terms(scheme, jac, r_d, rdot_d, pos, step)
        return
    for r in range(pos.shape[0]):
        step.rdot[r] = rdot_d[r] + scheme.kappa * (r_d[r] - pos[r])
