"""Compiled forward kinematics and position Jacobian of a revolute DH chain.

A chain is a :class:`Chain`: the (n, 4) DH rows (d, a, α, θ offset) [m, m, rad, rad] with
cos α and sin α computed once (they are constant), the convention, the base position and the
task axes.

- standard DH:  Tᵢ = Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ); joint i turns about z of frame i−1.
- modified DH (Craig): Tᵢ = Rx(αᵢ₋₁) Tx(aᵢ₋₁) Rz(θᵢ) Tz(dᵢ); joint i turns about z of frame i.

For a revolute joint the position Jacobian column is zᵢ × (p_e − pᵢ), with zᵢ and pᵢ the axis
and origin the joint turns about, and p_e the end-effector position.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Chain(NamedTuple):
    """A revolute DH chain as compiled code reads it.

    Attributes:
        dh: (n, 4) rows (d [m], a [m], α [rad], θ offset [rad]).
        cos_alpha, sin_alpha: cos α and sin α of every row (n,).
        modified: True for modified (Craig) DH, False for standard DH.
        base: (3,) position of frame 0 [m].
        axes: task rows of the 3-D position to keep, e.g. [0, 1, 2] or [0, 1] (planar).
    """

    dh: np.ndarray
    cos_alpha: np.ndarray
    sin_alpha: np.ndarray
    modified: bool
    base: np.ndarray
    axes: np.ndarray


def make_chain(dh: np.ndarray, modified: bool, base: np.ndarray, axes: np.ndarray) -> Chain:
    """A :class:`Chain` from DH rows (float64 copies, C-contiguous)."""
    dh = np.ascontiguousarray(dh, dtype=np.float64)
    return Chain(
        dh=dh,
        cos_alpha=np.cos(dh[:, 2]),
        sin_alpha=np.sin(dh[:, 2]),
        modified=bool(modified),
        base=np.ascontiguousarray(base, dtype=np.float64),
        axes=np.ascontiguousarray(axes, dtype=np.int64),
    )


@njit(cache=True, inline="always")
def _compose(W, o, ct, st, d, a, ca, sa, modified):
    """Apply one DH transform to the running frame in place: rotation R = W[o:o+3, 0:3],
    position p = W[o+3, 0:3] (addressed by index: a view would cost more than the math)."""
    # columns of the running rotation
    if modified:
        # Rx(α) Tx(a) first
        W[o + 3, 0] += a * W[o + 0, 0]
        W[o + 3, 1] += a * W[o + 1, 0]
        W[o + 3, 2] += a * W[o + 2, 0]
        for r in range(3):
            y = W[o + r, 1]
            z = W[o + r, 2]
            W[o + r, 1] = ca * y + sa * z
            W[o + r, 2] = -sa * y + ca * z
        # then Rz(θ) Tz(d)
        for r in range(3):
            x = W[o + r, 0]
            y = W[o + r, 1]
            W[o + r, 0] = ct * x + st * y
            W[o + r, 1] = -st * x + ct * y
        W[o + 3, 0] += d * W[o + 0, 2]
        W[o + 3, 1] += d * W[o + 1, 2]
        W[o + 3, 2] += d * W[o + 2, 2]
    else:
        for r in range(3):
            x = W[o + r, 0]
            y = W[o + r, 1]
            W[o + r, 0] = ct * x + st * y
            W[o + r, 1] = -st * x + ct * y
        W[o + 3, 0] += d * W[o + 0, 2] + a * W[o + 0, 0]
        W[o + 3, 1] += d * W[o + 1, 2] + a * W[o + 1, 0]
        W[o + 3, 2] += d * W[o + 2, 2] + a * W[o + 2, 0]
        for r in range(3):
            y = W[o + r, 1]
            z = W[o + r, 2]
            W[o + r, 1] = ca * y + sa * z
            W[o + r, 2] = -sa * y + ca * z


@njit(cache=True, inline="always")
def fk_jacobian(chain, q, pos, jac, work):
    """End-effector position and position Jacobian at joint angles q [rad].

    Args:
        chain: the :class:`Chain` (its frame 0 is translated by ``chain.base``).
        q: (n,) joint angles [rad].
        pos: out, (len(chain.axes),) position [m].
        jac: out, (len(axes), n) position Jacobian [m/rad].
        work: scratch, (n + 4, 6): joint axes and origins, then the running frame.
    """
    dh = chain.dh
    modified = chain.modified
    base = chain.base
    axes = chain.axes
    n = dh.shape[0]
    o = n  # the running frame lives in rows n..n+3 of work
    for r in range(3):
        for k in range(3):
            work[o + r, k] = 1.0 if r == k else 0.0
        work[o + 3, r] = base[r]
    for i in range(n):
        d = dh[i, 0]
        a = dh[i, 1]
        ca = chain.cos_alpha[i]
        sa = chain.sin_alpha[i]
        th = q[i] + dh[i, 3]
        if modified:
            # the joint axis is z after Rx(α) Tx(a)
            px = work[o + 3, 0] + a * work[o + 0, 0]
            py = work[o + 3, 1] + a * work[o + 1, 0]
            pz = work[o + 3, 2] + a * work[o + 2, 0]
            work[i, 0] = -sa * work[o + 0, 1] + ca * work[o + 0, 2]
            work[i, 1] = -sa * work[o + 1, 1] + ca * work[o + 1, 2]
            work[i, 2] = -sa * work[o + 2, 1] + ca * work[o + 2, 2]
            work[i, 3] = px
            work[i, 4] = py
            work[i, 5] = pz
        else:
            work[i, 0] = work[o + 0, 2]
            work[i, 1] = work[o + 1, 2]
            work[i, 2] = work[o + 2, 2]
            work[i, 3] = work[o + 3, 0]
            work[i, 4] = work[o + 3, 1]
            work[i, 5] = work[o + 3, 2]
        _compose(work, o, np.cos(th), np.sin(th), d, a, ca, sa, modified)
    for r in range(axes.shape[0]):
        pos[r] = work[o + 3, axes[r]]
    for i in range(n):
        zx = work[i, 0]
        zy = work[i, 1]
        zz = work[i, 2]
        dx = work[o + 3, 0] - work[i, 3]
        dy = work[o + 3, 1] - work[i, 4]
        dz = work[o + 3, 2] - work[i, 5]
        cx = zy * dz - zz * dy
        cy = zz * dx - zx * dz
        cz = zx * dy - zy * dx
        for r in range(axes.shape[0]):
            ax = axes[r]
            jac[r, i] = cx if ax == 0 else (cy if ax == 1 else cz)
