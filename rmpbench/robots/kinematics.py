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

from rmpbench.errors import ConfigError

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
        general: some Rᵢ is not a rotation about x (nor the identity): the walk takes the
            general 3×3 product for every origin, else the product with Rx.
        sliding: the chain has a prismatic joint.
    """

    rot: np.ndarray
    trans: np.ndarray
    rot_kind: np.ndarray
    prismatic: np.ndarray
    axes: np.ndarray
    last_turns: bool
    general: bool
    sliding: bool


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
        raise ConfigError(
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
        sliding=bool(np.any(prismatic)),
    )


@njit(cache=True, forceinline=True, _nrt=False)
def _columns(R):
    """The x, y and z columns (3-tuples) of a row-major 3×3 R."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    return (r00, r10, r20), (r01, r11, r21), (r02, r12, r22)


@njit(cache=True, forceinline=True, _nrt=False)
def _matrix(x, y, z):
    """The row-major 3×3 matrix of columns x, y and z."""
    return (x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2])


@njit(cache=True, forceinline=True, _nrt=False)
def _turned(a, b, c, s):
    """Columns a, b turned by the angle of cosine c and sine s: c a + s b and −s a + c b."""
    return (
        (c * a[0] + s * b[0], c * a[1] + s * b[1], c * a[2] + s * b[2]),
        (-s * a[0] + c * b[0], -s * a[1] + c * b[1], -s * a[2] + c * b[2]),
    )


@njit(cache=True, forceinline=True, _nrt=False)
def _turn_z(R, ct, st):
    """R times Rz(θ): its x and y columns turned by θ."""
    x, y, z = _columns(R)
    x, y = _turned(x, y, ct, st)
    return _matrix(x, y, z)


@njit(cache=True, forceinline=True, _nrt=False)
def _turn_x(R, ca, sa):
    """R times Rx(α) (cos α = ca, sin α = sa): its y and z columns turned by α; for cos α = 0
    an exchange with a sign, y = sa z and z = −sa y (the values of the products with 0 and
    ±1)."""
    if sa == 0.0 and ca == 1.0:
        return R
    x, y, z = _columns(R)
    if ca == 0.0:
        return _matrix(x, (sa * z[0], sa * z[1], sa * z[2]), (-sa * y[0], -sa * y[1], -sa * y[2]))
    y, z = _turned(y, z, ca, sa)
    return _matrix(x, y, z)


@njit(cache=True, forceinline=True, _nrt=False)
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


@njit(cache=True, forceinline=True, _nrt=False)
def _translate(R, p, tx, ty, tz):
    """p + R t, terms whose t entry is 0 left out, in the DH product's order for t = (a, 0,
    d): p + (d z + a x)."""
    px, py, pz = p
    if ty != 0.0:
        px += R[0] * tx + R[1] * ty + R[2] * tz
        py += R[3] * tx + R[4] * ty + R[5] * tz
        pz += R[6] * tx + R[7] * ty + R[8] * tz
    elif tx == 0.0:
        if tz != 0.0:
            px += tz * R[2]
            py += tz * R[5]
            pz += tz * R[8]
    elif tz == 0.0:
        px += tx * R[0]
        py += tx * R[3]
        pz += tx * R[6]
    else:
        px += tz * R[2] + tx * R[0]
        py += tz * R[5] + tx * R[3]
        pz += tz * R[8] + tx * R[6]
    return (px, py, pz)


@njit(cache=True, forceinline=True, _nrt=False)
def _origin(rot, trans, general, i, R, p):
    """The running frame (R: nine entries, R[3r + k] = component r of axis k; p: position)
    times the fixed transform Fᵢ: p += R tᵢ, then R Rᵢ (a rotation about x unless
    ``general``). Arrays and scalars, not the chain, are passed: a named tuple handed to
    a helper costs a reference count per array and call."""
    p = _translate(R, p, trans[i, 0], trans[i, 1], trans[i, 2])
    if general:
        return _times(R, rot, i), p
    return _turn_x(R, rot[i, 4], rot[i, 7]), p


@njit(cache=True, forceinline=True, _nrt=False)
def _move(prismatic, qi, R, p, ct, st):
    """The frame moved by a joint: turned by qi about z (cos, sin: ct, st) or slid by qi
    along z."""
    if prismatic:
        return R, (p[0] + qi * R[2], p[1] + qi * R[5], p[2] + qi * R[8])
    return _turn_z(R, ct, st), p


@njit(cache=True, forceinline=True, _nrt=False)
def _cos_sin(prismatic, q, work, count):
    """cos qᵢ and sin qᵢ of the first ``count`` revolute joints into work[i, :2]."""
    for i in range(count):
        if not prismatic[i]:
            work[i, 0] = np.cos(q[i])
            work[i, 1] = np.sin(q[i])


@njit(cache=True, forceinline=True, _nrt=False)
def _keep_axis(work, i, R, p):
    """Joint i's axis zᵢ (the running frame's z) and origin pᵢ into work[i]."""
    work[i, 0] = R[2]
    work[i, 1] = R[5]
    work[i, 2] = R[8]
    work[i, 3] = p[0]
    work[i, 4] = p[1]
    work[i, 5] = p[2]


@njit(cache=True, forceinline=True, _nrt=False)
def _tip_position(chain, q, work, general, sliding):
    """The tip's position at q, with every joint's axis and origin in work[:n] (the tip's
    rotation is not needed: past the last joint only t_n is applied, and with
    ``chain.last_turns`` False the last turn is left out too). ``general`` and ``sliding``
    (the chain has a prismatic joint) are passed as constants by :func:`fk_jacobian`: a
    choice made per joint inside the walk (a branch on the joint's kind) costs half the
    walk's time again, so the Rx-only revolute walk has its own compiled copy."""
    rot, trans, prismatic = chain.rot, chain.trans, chain.prismatic
    last_turns = chain.last_turns
    n = prismatic.shape[0]
    # cos q and sin q first, into the rows the joint axes take later: the walk below then
    # makes no call, and its running frame stays in registers
    _cos_sin(prismatic, q, work, n if last_turns else n - 1)
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    R, p = _origin(rot, trans, general, 0, R, (0.0, 0.0, 0.0))
    for i in range(n):
        ct = work[i, 0]
        st = work[i, 1]
        _keep_axis(work, i, R, p)
        if i == n - 1 and not last_turns:
            return _translate(R, p, trans[n, 0], trans[n, 1], trans[n, 2])
        if sliding:
            R, p = _move(prismatic[i], q[i], R, p, ct, st)
        else:
            R = _turn_z(R, ct, st)
        R, p = _origin(rot, trans, general, i + 1, R, p)
    return p


@njit(cache=True, forceinline=True, _nrt=False)
def _position_and_columns(prismatic, sliding, axes, p, n, work, pos, jac):
    """The tip position p_e on the task axes, and the Jacobian's columns zᵢ × (p_e − pᵢ)
    (revolute) or zᵢ (prismatic; only looked at when ``sliding``, a constant) from the joint
    axes and origins in work."""
    px, py, pz = p
    for r in range(axes.shape[0]):
        ax = axes[r]
        pos[r] = px if ax == 0 else (py if ax == 1 else pz)
    for i in range(n):
        zx = work[i, 0]
        zy = work[i, 1]
        zz = work[i, 2]
        if sliding:
            slide = prismatic[i]
        else:
            slide = False
        if slide:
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


@njit(cache=True, forceinline=True, _nrt=False)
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
    prismatic, axes = chain.prismatic, chain.axes
    n = prismatic.shape[0]
    if chain.general or chain.sliding:
        p = _general_tip_position(chain, q, work)
        _position_and_columns(prismatic, True, axes, p, n, work, pos, jac)
    else:
        p = _tip_position(chain, q, work, False, False)
        _position_and_columns(prismatic, False, axes, p, n, work, pos, jac)


@njit(cache=True)
def _general_tip_position(chain, q, work):
    """:func:`_tip_position` of a chain with general origins or a prismatic joint: a call,
    not inlined, so that the walk of the Rx-only revolute chains (every DH chain) keeps
    the caller's code as small as the DH code had it."""
    return _tip_position(chain, q, work, True, True)


@njit(cache=True)
def fk_pose(chain, q, T, work):
    """The tip's homogeneous transform T (4, 4) at q (out), every turn included."""
    rot, trans, prismatic, general = chain.rot, chain.trans, chain.prismatic, chain.general
    n = prismatic.shape[0]
    _cos_sin(prismatic, q, work, n)
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    p = (0.0, 0.0, 0.0)
    for i in range(n):
        R, p = _origin(rot, trans, general, i, R, p)
        R, p = _move(prismatic[i], q[i], R, p, work[i, 0], work[i, 1])
    R, p = _origin(rot, trans, True, n, R, p)  # the general product: exact for any R_n
    T[:] = 0.0
    for r in range(3):
        for k in range(3):
            T[r, k] = R[3 * r + k]
        T[r, 3] = p[r]
    T[3, 3] = 1.0
