"""Compiled forward kinematics and position Jacobian of a general serial chain.

A chain is a :class:`Chain`: n joints, each a fixed origin transform Fᵢ = (Rᵢ, tᵢ) followed
by a turn about (revolute) or a slide along (prismatic) the z axis of the frame Fᵢ reaches,
and a fixed tip transform F_n past the last joint:

    T(q) = F₀ J₀(q₀) F₁ J₁(q₁) … F_{n−1} J_{n−1}(q_{n−1}) F_n,
    Jᵢ(q) = Rz(q) (revolute) or Tz(q) (prismatic).

Every joint axis is z: a URDF joint about any unit axis a is brought to it by a rotation Q
with Q e_z = a (Rot(a, q) = Q Rz(q) Qᵀ), Q folded into its origin and Qᵀ into the next
(:mod:`rmpbench.robots.urdf`); a DH row is the case Fᵢ = (Rx(α) Rz(offset), (a, 0, d))
(:mod:`rmpbench.robots.chain`). Entries of the Rᵢ within 1e-15 of 0 are taken as 0 (cos of a
multiple of π/2 is the rounding of the argument, not the geometry), so that origins that are
a rotation about x, or none, take the short products below: for a DH chain the arithmetic is
that of composing the DH transforms one by one, operation for operation.

For a revolute joint the position Jacobian column is zᵢ × (p_e − pᵢ), for a prismatic one zᵢ,
with zᵢ and pᵢ the axis and origin of joint i and p_e the tip's position (eq. (2)).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

#: Kinds of a fixed rotation Rᵢ: the identity, a rotation about x, any other.
ROT_IDENTITY, ROT_X, ROT_GENERAL = 0, 1, 2

#: |entry| at or below this is 0 (a multiple of π/2 up to its rounding).
_ZERO = 1e-15


class Chain(NamedTuple):
    """A serial chain as compiled code reads it (see the module docstring).

    Attributes:
        rot: (n+1, 9) the fixed rotations R₀ … R_n, row-major (rot[i, 3r + k] = R[r, k]).
        trans: (n+1, 3) the fixed translations t₀ … t_n [m] (t₀ holds the base position).
        rot_kind: (n+1,) ROT_IDENTITY, ROT_X or ROT_GENERAL for each Rᵢ.
        prismatic: (n,) True for a prismatic joint (q [m]), False for a revolute one (q [rad]).
        axes: task rows of the 3-D tip position to keep, e.g. [0, 1, 2] or [0, 1] (planar).
        last_turns: False when the last joint's q cannot move the tip (revolute, and t_n on
            its axis): its cos and sin are then not computed.
    """

    rot: np.ndarray
    trans: np.ndarray
    rot_kind: np.ndarray
    prismatic: np.ndarray
    axes: np.ndarray
    last_turns: bool
    general: bool


def _kind(R: np.ndarray) -> int:
    if np.array_equal(R, np.eye(3)):
        return ROT_IDENTITY
    if R[0, 0] == 1.0 and not R[0, 1:].any() and not R[1:, 0].any():
        return ROT_X
    return ROT_GENERAL


def make_chain(
    rotations: np.ndarray, translations: np.ndarray, prismatic: np.ndarray, axes: np.ndarray
) -> Chain:
    """A :class:`Chain` from the fixed transforms (n+1 rotations (3, 3) and translations
    (3,) [m]) and the joint kinds (n,), as float64 C-contiguous copies; rotation entries
    within 1e-15 of 0 become 0."""
    R = np.array(rotations, dtype=np.float64).reshape(-1, 3, 3)
    R = np.where(np.abs(R) <= _ZERO, 0.0, R)
    t = np.ascontiguousarray(translations, dtype=np.float64).reshape(-1, 3)
    prismatic = np.ascontiguousarray(prismatic, dtype=np.bool_).reshape(-1)
    n = prismatic.shape[0]
    if n < 1 or R.shape[0] != n + 1 or t.shape[0] != n + 1:
        raise ValueError(
            f"chain: need n ≥ 1 joints and n + 1 fixed transforms, got {n} joints, "
            f"{R.shape[0]} rotations and {t.shape[0]} translations"
        )
    tip = t[n]
    last_turns = bool(prismatic[n - 1] or tip[0] != 0.0 or tip[1] != 0.0)
    kinds = np.array([_kind(r) for r in R], dtype=np.int64)
    return Chain(
        rot=np.ascontiguousarray(R.reshape(n + 1, 9)),
        trans=t,
        rot_kind=kinds,
        prismatic=prismatic,
        axes=np.ascontiguousarray(axes, dtype=np.int64),
        last_turns=last_turns,
        general=bool(np.any(kinds == ROT_GENERAL)),
    )


@njit(cache=True, inline="always")
def _turn_z(R, ct, st):
    """R times Rz(θ): its x and y axes turned by θ."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    return (
        ct * r00 + st * r01,
        -st * r00 + ct * r01,
        r02,
        ct * r10 + st * r11,
        -st * r10 + ct * r11,
        r12,
        ct * r20 + st * r21,
        -st * r20 + ct * r21,
        r22,
    )


@njit(cache=True, inline="always")
def _turn_x(R, ca, sa):
    """R times Rx(α) (cos α = ca, sin α = sa): its y and z axes turned by α; an exchange
    with a sign for cos α = 0 (the same values as the products with 1, 0 and ±1)."""
    if sa == 0.0 and ca == 1.0:
        return R
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    if ca == 0.0:
        return (r00, sa * r02, -sa * r01, r10, sa * r12, -sa * r11, r20, sa * r22, -sa * r21)
    return (
        r00,
        ca * r01 + sa * r02,
        -sa * r01 + ca * r02,
        r10,
        ca * r11 + sa * r12,
        -sa * r11 + ca * r12,
        r20,
        ca * r21 + sa * r22,
        -sa * r21 + ca * r22,
    )


@njit(cache=True, inline="always")
def _times(R, M, i):
    """R times the fixed rotation M[i] (row-major), each entry Σₖ R[r, k] M[k, c]."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    m00, m01, m02 = M[i, 0], M[i, 1], M[i, 2]
    m10, m11, m12 = M[i, 3], M[i, 4], M[i, 5]
    m20, m21, m22 = M[i, 6], M[i, 7], M[i, 8]
    return (
        r00 * m00 + r01 * m10 + r02 * m20,
        r00 * m01 + r01 * m11 + r02 * m21,
        r00 * m02 + r01 * m12 + r02 * m22,
        r10 * m00 + r11 * m10 + r12 * m20,
        r10 * m01 + r11 * m11 + r12 * m21,
        r10 * m02 + r11 * m12 + r12 * m22,
        r20 * m00 + r21 * m10 + r22 * m20,
        r20 * m01 + r21 * m11 + r22 * m21,
        r20 * m02 + r21 * m12 + r22 * m22,
    )


@njit(cache=True, inline="always")
def _translate(chain, i, R, p):
    """p + R tᵢ: the sum of the terms whose tᵢ entry is not 0, then added to p (as the DH
    product does)."""
    t = chain.trans
    tx, ty, tz = t[i, 0], t[i, 1], t[i, 2]
    dx = dy = dz = 0.0
    if tx != 0.0:
        dx = R[0] * tx
        dy = R[3] * tx
        dz = R[6] * tx
    if ty != 0.0:
        dx += R[1] * ty
        dy += R[4] * ty
        dz += R[7] * ty
    if tz != 0.0:
        dx += R[2] * tz
        dy += R[5] * tz
        dz += R[8] * tz
    return (p[0] + dx, p[1] + dy, p[2] + dz)


@njit(cache=True, inline="always")
def _origin(chain, i, R, p):
    """The running frame (R: nine entries, R[3r + k] = component r of axis k; p: position)
    times the fixed transform Fᵢ: p += R tᵢ, then R Rᵢ (nothing for the identity)."""
    p = _translate(chain, i, R, p)
    if chain.general:
        return _times(R, chain.rot, i), p
    return _turn_x(R, chain.rot[i, 4], chain.rot[i, 7]), p


@njit(cache=True, inline="always")
def _move(chain, i, R, p, q, ct, st):
    """The frame moved by joint i: turned by q about z (cos, sin: ct, st) or slid by q
    along z."""
    if chain.prismatic[i]:
        return R, (p[0] + q[i] * R[2], p[1] + q[i] * R[5], p[2] + q[i] * R[8])
    return _turn_z(R, ct, st), p


@njit(cache=True, inline="always")
def _joint(chain, i, R, p, q, work):
    """Joint i's axis zᵢ and origin pᵢ into work[i], then the frame moved by the joint:
    turned by q about z (cos, sin read from work[i, :2]) or slid by q along z."""
    ct = work[i, 0]
    st = work[i, 1]
    work[i, 0] = R[2]
    work[i, 1] = R[5]
    work[i, 2] = R[8]
    work[i, 3] = p[0]
    work[i, 4] = p[1]
    work[i, 5] = p[2]
    if chain.prismatic[i]:
        return R, (p[0] + q[i] * R[2], p[1] + q[i] * R[5], p[2] + q[i] * R[8])
    return _turn_z(R, ct, st), p


@njit(cache=True, inline="always")
def _tip_position(chain, q, work):
    """The tip's position at q, with every joint's axis and origin in work[:n] (the tip's
    rotation is not needed: past the last joint only t_n is applied, and with
    ``chain.last_turns`` False the last turn is left out too)."""
    n = chain.prismatic.shape[0]
    # cos q and sin q first, into the rows the joint axes take later: the walk below then
    # makes no call, and its running frame stays in registers
    for i in range(n if chain.last_turns else n - 1):
        if not chain.prismatic[i]:
            work[i, 0] = np.cos(q[i])
            work[i, 1] = np.sin(q[i])
    R, p = _origin(chain, 0, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    for i in range(n):
        ct = work[i, 0]
        st = work[i, 1]
        work[i, 0] = R[2]
        work[i, 1] = R[5]
        work[i, 2] = R[8]
        work[i, 3] = p[0]
        work[i, 4] = p[1]
        work[i, 5] = p[2]
        if i == n - 1:
            if chain.last_turns:
                R, p = _move(chain, i, R, p, q, ct, st)
            break
        R, p = _move(chain, i, R, p, q, ct, st)
        R, p = _origin(chain, i + 1, R, p)
    return _translate(chain, n, R, p)


@njit(cache=True, inline="always")
def _position_and_columns(chain, p, n, work, pos, jac):
    """The tip position p_e on the task axes, and the Jacobian's columns zᵢ × (p_e − pᵢ)
    (revolute) or zᵢ (prismatic) from the joint axes and origins in work."""
    axes = chain.axes
    px, py, pz = p
    for r in range(axes.shape[0]):
        ax = axes[r]
        pos[r] = px if ax == 0 else (py if ax == 1 else pz)
    for i in range(n):
        zx = work[i, 0]
        zy = work[i, 1]
        zz = work[i, 2]
        if chain.prismatic[i]:
            cx, cy, cz = zx, zy, zz
        else:
            dx = px - work[i, 3]
            dy = py - work[i, 4]
            dz = pz - work[i, 5]
            cx = zy * dz - zz * dy
            cy = zz * dx - zx * dz
            cz = zx * dy - zy * dx
        for r in range(axes.shape[0]):
            ax = axes[r]
            jac[r, i] = cx if ax == 0 else (cy if ax == 1 else cz)


@njit(cache=True, inline="always")
def fk_jacobian(chain, q, pos, jac, work):
    """Tip position and position Jacobian at joint values q (eq. (2)); allocates nothing.

    The running frame lives in scalars (registers), and each joint's axis zᵢ and origin pᵢ
    are kept in ``work`` for the Jacobian columns.

    Args:
        chain: the :class:`Chain`.
        q: (n,) joint values [rad, or m for a prismatic joint].
        pos: out, (len(chain.axes),) position [m].
        jac: out, (len(axes), n) position Jacobian [m/rad, or m/m].
        work: scratch, at least (n, 6) (callers pass (n + 4, 6)).
    """
    p = _tip_position(chain, q, work)
    _position_and_columns(chain, p, chain.prismatic.shape[0], work, pos, jac)


@njit(cache=True)
def fk_pose(chain, q, T, work):
    """The tip's homogeneous transform T (4, 4) at q (out), every turn included."""
    n = chain.prismatic.shape[0]
    for i in range(n):
        if not chain.prismatic[i]:
            work[i, 0] = np.cos(q[i])
            work[i, 1] = np.sin(q[i])
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    p = (0.0, 0.0, 0.0)
    for i in range(n):
        R, p = _origin(chain, i, R, p)
        R, p = _joint(chain, i, R, p, q, work)
    R, p = _origin(chain, n, R, p)
    T[:] = 0.0
    for r in range(3):
        for k in range(3):
            T[r, k] = R[3 * r + k]
        T[r, 3] = p[r]
    T[3, 3] = 1.0
