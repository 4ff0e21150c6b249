"""Compiled forward kinematics and position Jacobian of a revolute DH chain.

A chain is a :class:`Chain`: the (n, 4) DH rows (d, a, α, θ offset) [m, m, rad, rad] with
cos α and sin α computed once (they are constant; a value within 1e-15 of 0 is taken as 0:
α a multiple of π/2, for which cos(fl(π/2)) = 6.1e-17 is the rounding of the argument, not
the geometry), the convention, the base position and the task axes.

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


#: |cos α|, |sin α| at or below this are 0 (α a multiple of π/2 up to its rounding).
_ZERO_TRIG = 1e-15


def _snapped(values: np.ndarray) -> np.ndarray:
    return np.where(np.abs(values) <= _ZERO_TRIG, 0.0, values)


def make_chain(dh: np.ndarray, modified: bool, base: np.ndarray, axes: np.ndarray) -> Chain:
    """A :class:`Chain` from DH rows (float64 copies, C-contiguous)."""
    dh = np.ascontiguousarray(dh, dtype=np.float64)
    return Chain(
        dh=dh,
        cos_alpha=_snapped(np.cos(dh[:, 2])),
        sin_alpha=_snapped(np.sin(dh[:, 2])),
        modified=bool(modified),
        base=np.ascontiguousarray(base, dtype=np.float64),
        axes=np.ascontiguousarray(axes, dtype=np.int64),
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
    """R times Rx(α): its y and z axes turned by α; nothing for α = 0, an exchange with a
    sign for cos α = 0 (the same values as the products with 1, 0 and ±1)."""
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
def _standard(R, p, ct, st, d, a, ca, sa):
    """The running frame (R: the nine entries, R[3r + k] = component r of axis k; p: the
    position) times Rz(θ) Tz(d) Tx(a) Rx(α), in the order of operations of the frame
    product: the x, y axes turned by θ, then p += d·z + a·x (a term that is 0 left out),
    then the y, z axes by α."""
    R = _turn_z(R, ct, st)
    px, py, pz = p
    if a == 0.0:
        if d != 0.0:
            px += d * R[2]
            py += d * R[5]
            pz += d * R[8]
    elif d == 0.0:
        px += a * R[0]
        py += a * R[3]
        pz += a * R[6]
    else:
        px += d * R[2] + a * R[0]
        py += d * R[5] + a * R[3]
        pz += d * R[8] + a * R[6]
    return _turn_x(R, ca, sa), (px, py, pz)


@njit(cache=True, inline="always")
def _modified(R, p, ct, st, d, a, ca, sa):
    """The running frame times Rx(α) Tx(a) Rz(θ) Tz(d) (modified DH), in the order of
    operations of the frame product: p += a·x, the y, z axes turned by α, the x, y axes by
    θ, then p += d·z."""
    px, py, pz = p
    if a != 0.0:
        px += a * R[0]
        py += a * R[3]
        pz += a * R[6]
    R = _turn_z(_turn_x(R, ca, sa), ct, st)
    if d != 0.0:
        px += d * R[2]
        py += d * R[5]
        pz += d * R[8]
    return R, (px, py, pz)


@njit(cache=True, inline="always")
def _joint_axis(work, i, R, p, a, ca, sa, modified):
    """Joint i's axis zᵢ and origin pᵢ into work[i] from the running frame before joint i
    (modified DH: after Rx(α) Tx(a))."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    px, py, pz = p
    if modified:
        work[i, 0] = -sa * r01 + ca * r02
        work[i, 1] = -sa * r11 + ca * r12
        work[i, 2] = -sa * r21 + ca * r22
        work[i, 3] = px + a * r00
        work[i, 4] = py + a * r10
        work[i, 5] = pz + a * r20
    else:
        work[i, 0] = r02
        work[i, 1] = r12
        work[i, 2] = r22
        work[i, 3] = px
        work[i, 4] = py
        work[i, 5] = pz


@njit(cache=True, inline="always")
def _last_joint(R, p, work, i, d, a, modified):
    """The end-effector position past a last joint i whose θ cannot move it: p + a·x
    (modified DH) then + d·zᵢ, terms that are 0 left out."""
    px, py, pz = p
    if modified:
        if a != 0.0:
            px += a * R[0]
            py += a * R[3]
            pz += a * R[6]
        zx, zy, zz = work[i, 0], work[i, 1], work[i, 2]
    else:
        zx, zy, zz = R[2], R[5], R[8]
    if d != 0.0:
        px += d * zx
        py += d * zy
        pz += d * zz
    return (px, py, pz)


@njit(cache=True, inline="always")
def _position_and_columns(p, axes, n, work, pos, jac):
    """The end-effector position p_e on the task axes, and the Jacobian's columns
    zᵢ × (p_e − pᵢ) from the joint axes and origins in work."""
    px, py, pz = p
    for r in range(axes.shape[0]):
        ax = axes[r]
        pos[r] = px if ax == 0 else (py if ax == 1 else pz)
    for i in range(n):
        zx = work[i, 0]
        zy = work[i, 1]
        zz = work[i, 2]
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
    """End-effector position and position Jacobian at joint angles q [rad].

    The running frame lives in scalars (registers), and each joint's axis zᵢ and origin pᵢ
    are kept in ``work`` for the Jacobian columns zᵢ × (p_e − pᵢ). cos θ and sin θ are
    computed once per joint, and not at all for the last joint where it cannot move the
    end effector (modified DH always; standard DH when its a = 0: p_e = p + d·z there, and
    z is not turned by θ). The arithmetic is that of the frame product, operation for
    operation, so the results are those of composing the DH transforms one by one.

    Args:
        chain: the :class:`Chain` (its frame 0 is translated by ``chain.base``).
        q: (n,) joint angles [rad].
        pos: out, (len(chain.axes),) position [m].
        jac: out, (len(axes), n) position Jacobian [m/rad].
        work: scratch, (n + 4, 6) (rows 0..n−1: the joint axes and origins).
    """
    dh = chain.dh
    modified = chain.modified
    base = chain.base
    axes = chain.axes
    cos_alpha = chain.cos_alpha
    sin_alpha = chain.sin_alpha
    n = dh.shape[0]
    # θ of the last joint turns nothing the position depends on (modified DH; standard
    # DH with a = 0: there p_e = p + d·z, and z is not turned by θ)
    last_turns = not modified and dh[n - 1, 1] != 0.0
    # cos θ and sin θ first, into the rows the joint axes take later: the chain below then
    # makes no call, and its running frame stays in registers
    for i in range(n if last_turns else n - 1):
        th = q[i] + dh[i, 3]
        work[i, 0] = np.cos(th)
        work[i, 1] = np.sin(th)
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    p = (base[0], base[1], base[2])
    for i in range(n):
        d = dh[i, 0]
        a = dh[i, 1]
        ca = cos_alpha[i]
        sa = sin_alpha[i]
        ct = work[i, 0]
        st = work[i, 1]
        _joint_axis(work, i, R, p, a, ca, sa, modified)
        if i == n - 1 and not last_turns:
            p = _last_joint(R, p, work, i, d, a, modified)
            break
        if modified:
            R, p = _modified(R, p, ct, st, d, a, ca, sa)
        else:
            R, p = _standard(R, p, ct, st, d, a, ca, sa)
    _position_and_columns(p, axes, n, work, pos, jac)
