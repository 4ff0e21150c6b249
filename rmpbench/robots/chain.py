"""A serial chain: fixed transforms, joint kinds, limits and a start configuration, with a
plain API; :func:`dh_transforms` brings DH rows to it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpbench.errors import ConfigError
from rmpbench.robots.kinematics import Chain, fk_jacobian, fk_pose, make_chain


def _rx(alpha: float) -> np.ndarray:
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])


def _rz(theta: float) -> np.ndarray:
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])


def dh_transforms(
    dh: np.ndarray, modified: bool, base: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The n+1 fixed transforms (rotations (n+1, 3, 3), translations (n+1, 3) [m]) of a
    revolute DH chain as :mod:`rmpbench.robots.kinematics` takes it.

    Rows (d, a, α, θ offset) [m, m, rad, rad]; standard DH Tᵢ = Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ),
    modified DH (Craig) Tᵢ = Rx(αᵢ₋₁) Tx(aᵢ₋₁) Rz(θᵢ) Tz(dᵢ) (the row holding dᵢ, aᵢ₋₁,
    αᵢ₋₁). Both are F₀ Rz(θ₀) F₁ Rz(θ₁) … Rz(θ_{n−1}) F_n with Fᵢ = (Rx(α) Rz(offsetᵢ),
    (a, 0, d)): standard DH takes α, a, d of row i−1 (F₀: the base, F_n: the last row),
    modified DH α, a of row i and d of row i−1 (F_n: Tz(d) of the last row).
    """
    dh = np.asarray(dh, dtype=np.float64)
    n = dh.shape[0]
    rot = np.zeros((n + 1, 3, 3))
    trans = np.zeros((n + 1, 3))
    for i in range(n + 1):
        if modified:
            a, alpha = (dh[i, 1], dh[i, 2]) if i < n else (0.0, 0.0)
            d = dh[i - 1, 0] if i > 0 else 0.0
        else:
            d, a, alpha = dh[i - 1, :3] if i > 0 else (0.0, 0.0, 0.0)
        offset = dh[i, 3] if i < n else 0.0
        rot[i] = _rx(alpha) if offset == 0.0 else _rx(alpha) @ _rz(offset)
        trans[i] = (a, 0.0, d)
    trans[0] += np.asarray(base, dtype=np.float64)
    return rot, trans


#: The robot's per-joint arrays (n,), float64 and contiguous: the joint limits θ⁻, θ⁺ [rad]
#: (eq. (7)), the joint-velocity limits θ̇⁻, θ̇⁺ [rad/s] (eq. (8)) and θ(0) [rad]; compiled
#: code reads them in this order (:data:`rmpbench.compiled.bundles.RobotBundle`).
JOINT_ARRAYS: tuple[str, ...] = ("q_min", "q_max", "qd_min", "qd_max", "q0")


@dataclass(frozen=True)
class Robot:
    """A serial chain whose task is the tip position (or some of its axes).

    Attributes:
        name: catalogue name (or the URDF's robot name).
        rotations: (n+1, 3, 3) and translations: (n+1, 3) [m], the fixed transforms
            F₀ … F_n of :mod:`rmpbench.robots.kinematics` (F₀ holds the base).
        prismatic: (n,) True for a prismatic joint.
        axes: which position axes form the task (m = len(axes)).
        q_min, q_max: joint limits θ⁻, θ⁺ [rad] (eq. (7)).
        qd_min, qd_max: joint-velocity limits θ̇⁻, θ̇⁺ [rad/s] (eq. (8)).
        q0: start configuration θ(0) [rad].
    """

    name: str
    rotations: np.ndarray
    translations: np.ndarray
    prismatic: np.ndarray
    axes: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    q0: np.ndarray

    def __post_init__(self) -> None:
        # one layout for every robot, so that one compiled loop serves them all (a column
        # of a URDF's limit table is a strided view, which numba types apart and compiles
        # every loop again for)
        for key in JOINT_ARRAYS:
            value = np.ascontiguousarray(getattr(self, key), dtype=np.float64)
            object.__setattr__(self, key, value)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.prismatic.shape[0]

    @property
    def m(self) -> int:
        """Task dimension."""
        return self.axes.shape[0]

    def chain(self) -> Chain:
        """The chain as compiled code reads it (fixed transforms, joint kinds, task axes)."""
        return make_chain(self.rotations, self.translations, self.prismatic, self.axes)

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.n,):
            raise ValueError(f"q: expected shape ({self.n},) for {self.name}, got {q.shape}")
        return q

    def fk(self, q) -> np.ndarray:
        """End-effector position [m] (the task axes) at joint angles q [rad]."""
        return self.fk_jacobian(q)[0]

    def jacobian(self, q) -> np.ndarray:
        """Position Jacobian 𝒥(θ) [m/rad], shape (m, n) (eq. (2))."""
        return self.fk_jacobian(q)[1]

    def fk_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(position, Jacobian) at q in one pass."""
        q = self._check_q(q)
        pos = np.zeros(self.m)
        jac = np.zeros((self.m, self.n))
        work = np.zeros((self.n + 4, 6))
        fk_jacobian(self.chain(), q, pos, jac, work)
        return pos, jac

    def pose(self, q) -> np.ndarray:
        """The tip's homogeneous transform (4, 4) [m] at q."""
        q = self._check_q(q)
        T = np.zeros((4, 4))
        fk_pose(self.chain(), q, T, np.zeros((self.n + 4, 6)))
        return T

    def with_limits(self, **overrides) -> Robot:
        """A copy with some of q_min, q_max, qd_min, qd_max, q0 replaced."""
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for key, value in overrides.items():
            if key not in JOINT_ARRAYS:
                raise ConfigError(f"{key}: not a limit of a robot ({', '.join(JOINT_ARRAYS)})")
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (self.n,):
                raise ConfigError(
                    f"{key}: expected {self.n} values for {self.name}, got {arr.shape}"
                )
            fields[key] = arr
        robot = Robot(**fields)
        robot.validate()
        return robot

    def validate(self) -> None:
        """Check shapes, finite values, q_min < q_max, qd_min < 0 < qd_max, q0 in limits."""
        for key in JOINT_ARRAYS:
            arr = getattr(self, key)
            if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
                raise ConfigError(f"{key}: expected {self.n} finite values for {self.name}")
        if np.any(self.q_min >= self.q_max):
            raise ConfigError(f"q_min, q_max: need q_min < q_max for every joint of {self.name}")
        if np.any(self.qd_min >= 0) or np.any(self.qd_max <= 0):
            raise ConfigError(f"qd_min, qd_max: need qd_min < 0 < qd_max for {self.name}")
        if np.any(self.q0 < self.q_min) or np.any(self.q0 > self.q_max):
            raise ConfigError(f"q0: start configuration outside the joint limits of {self.name}")
