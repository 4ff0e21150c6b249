"""Compiled forward kinematics and position Jacobian of a revolute DH chain.

A chain is an (n, 4) array of rows (d, a, α, θ offset) [m, m, rad, rad].

- standard DH:  Tᵢ = Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ); joint i turns about z of frame i−1.
- modified DH (Craig): Tᵢ = Rx(αᵢ₋₁) Tx(aᵢ₋₁) Rz(θᵢ) Tz(dᵢ); joint i turns about z of frame i.

For a revolute joint the position Jacobian column is zᵢ × (p_e − pᵢ), with zᵢ and pᵢ the axis
and origin the joint turns about, and p_e the end-effector position.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _compose(R, p, ct, st, d, a, ca, sa, modified):
    """Apply one DH transform to the running frame (R, p) in place."""
    # columns of the running rotation
    if modified:
        # Rx(α) Tx(a) first
        p[0] += a * R[0, 0]
        p[1] += a * R[1, 0]
        p[2] += a * R[2, 0]
        for r in range(3):
            y = R[r, 1]
            z = R[r, 2]
            R[r, 1] = ca * y + sa * z
            R[r, 2] = -sa * y + ca * z
        # then Rz(θ) Tz(d)
        for r in range(3):
            x = R[r, 0]
            y = R[r, 1]
            R[r, 0] = ct * x + st * y
            R[r, 1] = -st * x + ct * y
        p[0] += d * R[0, 2]
        p[1] += d * R[1, 2]
        p[2] += d * R[2, 2]
    else:
        for r in range(3):
            x = R[r, 0]
            y = R[r, 1]
            R[r, 0] = ct * x + st * y
            R[r, 1] = -st * x + ct * y
        p[0] += d * R[0, 2] + a * R[0, 0]
        p[1] += d * R[1, 2] + a * R[1, 0]
        p[2] += d * R[2, 2] + a * R[2, 0]
        for r in range(3):
            y = R[r, 1]
            z = R[r, 2]
            R[r, 1] = ca * y + sa * z
            R[r, 2] = -sa * y + ca * z


@njit(cache=True)
def fk_jacobian(dh, modified, base, q, axes, pos, jac, work):
    """End-effector position and position Jacobian at joint angles q [rad].

    Args:
        dh: (n, 4) rows (d, a, α, offset).
        modified: True for modified (Craig) DH, False for standard DH.
        base: (3,) base position [m] (the chain's frame 0 is translated by it).
        q: (n,) joint angles [rad].
        axes: task rows of the 3-D position to keep, e.g. [0, 1, 2] or [0, 1] (planar).
        pos: out, (len(axes),) position [m].
        jac: out, (len(axes), n) position Jacobian [m/rad].
        work: scratch, (n, 6) or larger: joint axes and origins.
    """
    n = dh.shape[0]
    R = np.eye(3)
    p = np.zeros(3)
    for k in range(3):
        p[k] = base[k]
    for i in range(n):
        d = dh[i, 0]
        a = dh[i, 1]
        al = dh[i, 2]
        th = q[i] + dh[i, 3]
        if modified:
            # the joint axis is z after Rx(α) Tx(a)
            ca = np.cos(al)
            sa = np.sin(al)
            px = p[0] + a * R[0, 0]
            py = p[1] + a * R[1, 0]
            pz = p[2] + a * R[2, 0]
            work[i, 0] = -sa * R[0, 1] + ca * R[0, 2]
            work[i, 1] = -sa * R[1, 1] + ca * R[1, 2]
            work[i, 2] = -sa * R[2, 1] + ca * R[2, 2]
            work[i, 3] = px
            work[i, 4] = py
            work[i, 5] = pz
        else:
            work[i, 0] = R[0, 2]
            work[i, 1] = R[1, 2]
            work[i, 2] = R[2, 2]
            work[i, 3] = p[0]
            work[i, 4] = p[1]
            work[i, 5] = p[2]
        _compose(R, p, np.cos(th), np.sin(th), d, a, np.cos(al), np.sin(al), modified)
    for r in range(axes.shape[0]):
        pos[r] = p[axes[r]]
    for i in range(n):
        zx = work[i, 0]
        zy = work[i, 1]
        zz = work[i, 2]
        dx = p[0] - work[i, 3]
        dy = p[1] - work[i, 4]
        dz = p[2] - work[i, 5]
        cx = zy * dz - zz * dy
        cy = zz * dx - zx * dz
        cz = zx * dy - zy * dx
        for r in range(axes.shape[0]):
            ax = axes[r]
            jac[r, i] = cx if ax == 0 else (cy if ax == 1 else cz)
