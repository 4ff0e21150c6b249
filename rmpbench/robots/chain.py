"""A revolute serial chain: DH rows, limits and a start configuration, with a plain API."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpbench.robots.kinematics import Chain, fk_jacobian, make_chain


@dataclass(frozen=True)
class Robot:
    """A revolute chain whose task is the end-effector position (or some of its axes).

    Attributes:
        name: catalogue name.
        dh: (n, 4) DH rows (d [m], a [m], α [rad], θ offset [rad]).
        modified: True for modified (Craig) DH, False for standard DH.
        base: (3,) position of frame 0 [m].
        axes: which position axes form the task (m = len(axes)).
        q_min, q_max: joint limits θ⁻, θ⁺ [rad] (eq. (7)).
        qd_min, qd_max: joint-velocity limits θ̇⁻, θ̇⁺ [rad/s] (eq. (8)).
        q0: start configuration θ(0) [rad].
    """

    name: str
    dh: np.ndarray
    modified: bool
    base: np.ndarray
    axes: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    q0: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.dh.shape[0]

    @property
    def m(self) -> int:
        """Task dimension."""
        return self.axes.shape[0]

    def chain(self) -> Chain:
        """The chain as compiled code reads it (DH rows, cos α, sin α, base, task axes)."""
        return make_chain(self.dh, self.modified, self.base, self.axes)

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

    def with_limits(self, **overrides) -> Robot:
        """A copy with some of q_min, q_max, qd_min, qd_max, q0 replaced."""
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for key, value in overrides.items():
            if key not in ("q_min", "q_max", "qd_min", "qd_max", "q0"):
                raise ValueError(
                    f"{key}: not a limit of a robot (q_min, q_max, qd_min, qd_max, q0)"
                )
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (self.n,):
                raise ValueError(
                    f"{key}: expected {self.n} values for {self.name}, got {arr.shape}"
                )
            fields[key] = arr
        robot = Robot(**fields)
        robot.validate()
        return robot

    def validate(self) -> None:
        """Check shapes, finite values, q_min < q_max, qd_min < 0 < qd_max, q0 in limits."""
        for key in ("q_min", "q_max", "qd_min", "qd_max", "q0"):
            arr = getattr(self, key)
            if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{key}: expected {self.n} finite values for {self.name}")
        if np.any(self.q_min >= self.q_max):
            raise ValueError(f"q_min, q_max: need q_min < q_max for every joint of {self.name}")
        if np.any(self.qd_min >= 0) or np.any(self.qd_max <= 0):
            raise ValueError(f"qd_min, qd_max: need qd_min < 0 < qd_max for {self.name}")
        if np.any(self.q0 < self.q_min) or np.any(self.q0 > self.q_max):
            raise ValueError(f"q0: start configuration outside the joint limits of {self.name}")
