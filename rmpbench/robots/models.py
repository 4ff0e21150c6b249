"""The robot catalogue: PUMA560, a planar n-link arm, and the Franka Emika Panda."""

from __future__ import annotations

import numpy as np

from rmpbench.errors import ConfigError
from rmpbench.robots.chain import Robot, dh_transforms

#: Flange offset d6 of the PUMA560 along z6 [m] (see :func:`puma560`).
PUMA560_FLANGE = 0.05625


def puma560(d6: float = PUMA560_FLANGE) -> Robot:
    """PUMA560, standard DH, base at the shoulder (no pedestal).

    Rows (d, a, α) = (0, 0, π/2), (0, 0.4318, 0), (0.15005, 0.0203, −π/2), (0.4318, 0, π/2),
    (0, 0, −π/2), (d6, 0, 0) [m, m, rad]: Corke's model (Robotics Toolbox ``Puma560``, after
    Armstrong, Khatib and Burdick 1986) without its 0.6718 m pedestal. d6 is the flange offset
    along z6 (default 0.05625 m): with d6 = 0 joints 4-6 do not move the wrist centre and the arm
    is not redundant for a position task. Joint limits from the paper's Table I; joint-velocity
    limits ±1.5 rad/s and θ(0) = [0, −π/4, 0, π/2, −π/4, 0] from its Section V.
    """
    dh = np.array(
        [
            [0.0, 0.0, np.pi / 2, 0.0],
            [0.0, 0.4318, 0.0, 0.0],
            [0.15005, 0.0203, -np.pi / 2, 0.0],
            [0.4318, 0.0, np.pi / 2, 0.0],
            [0.0, 0.0, -np.pi / 2, 0.0],
            [float(d6), 0.0, 0.0, 0.0],
        ]
    )
    return Robot(
        name="puma560",
        **_dh_chain(dh, modified=False),
        axes=np.array([0, 1, 2]),
        q_min=np.array([-2.7751, -3.1416, -0.9058, -1.9199, -1.7453, -3.1416]),
        q_max=np.array([2.7751, 0.7504, 3.1415, 2.9671, 0.0349, 3.1416]),
        qd_min=np.full(6, -1.5),
        qd_max=np.full(6, 1.5),
        q0=np.array([0.0, -np.pi / 4, 0.0, np.pi / 2, -np.pi / 4, 0.0]),
    )


def planar(n: int = 4, length: float = 1.0, qd_max: float = 1.5) -> Robot:
    """A planar n-link arm of total length ``length`` [m], links of equal length; task (x, y).

    Standard DH rows (0, length/n, 0). Joint limits ±π·(0.9) [rad], velocity limits ±qd_max
    [rad/s], start θᵢ(0) = π/(2n) (a quarter-circle arc, far from singular). A textbook chain
    (e.g. Siciliano et al., Robotics: Modelling, Planning and Control, §2.9.1) for the
    scaling study.
    """
    if not isinstance(n, int) or n < 3:
        raise ConfigError(f"n: a planar arm needs an integer n ≥ 3 joints, got {n!r}")
    if not length > 0:
        raise ConfigError(f"length: must be positive, got {length!r}")
    dh = np.zeros((n, 4))
    dh[:, 1] = length / n
    return Robot(
        name=f"planar{n}",
        **_dh_chain(dh, modified=False),
        axes=np.array([0, 1]),
        q_min=np.full(n, -0.9 * np.pi),
        q_max=np.full(n, 0.9 * np.pi),
        qd_min=np.full(n, -float(qd_max)),
        qd_max=np.full(n, float(qd_max)),
        q0=np.full(n, np.pi / (2 * n)),
    )


def panda() -> Robot:
    """Franka Emika Panda, modified DH as published by Franka Emika (FCI documentation).

    Rows (a_{i−1}, d_i, α_{i−1}): (0, 0.333, 0), (0, 0, −π/2), (0, 0.316, π/2),
    (0.0825, 0, π/2), (−0.0825, 0.384, −π/2), (0, 0, π/2), (0.088, 0, π/2), and the flange
    d = 0.107 m along z7, folded into row 7 as in the Robotics Toolbox ``Panda`` model; the
    end-effector is the flange (no gripper). Joint limits, velocity limits (2.175 rad/s for
    joints 1-4, 2.61 rad/s for 5-7) from the FCI documentation; θ(0) is the toolbox's
    ready pose qr.
    """
    # rows (d, a_{i-1}, alpha_{i-1}, offset)
    dh = np.array(
        [
            [0.333, 0.0, 0.0, 0.0],
            [0.0, 0.0, -np.pi / 2, 0.0],
            [0.316, 0.0, np.pi / 2, 0.0],
            [0.0, 0.0825, np.pi / 2, 0.0],
            [0.384, -0.0825, -np.pi / 2, 0.0],
            [0.0, 0.0, np.pi / 2, 0.0],
            [0.107, 0.088, np.pi / 2, 0.0],
        ]
    )
    return Robot(
        name="panda",
        **_dh_chain(dh, modified=True),
        axes=np.array([0, 1, 2]),
        q_min=np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]),
        q_max=np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
        qd_min=-np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
        qd_max=np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
        q0=np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, np.pi / 4]),
    )


def _dh_chain(dh: np.ndarray, modified: bool) -> dict:
    rot, trans = dh_transforms(dh, modified, np.zeros(3))
    return {"rotations": rot, "translations": trans, "prismatic": np.zeros(dh.shape[0], bool)}


_CATALOGUE = {"puma560": puma560, "planar": planar, "panda": panda}


def available_robots() -> list[str]:
    """Names accepted by :func:`get`."""
    return list(_CATALOGUE)


def get(name: str, **params) -> Robot:
    """The robot ``name`` ("puma560", "planar", "panda") built with ``params``."""
    try:
        factory = _CATALOGUE[name]
    except KeyError:
        raise ConfigError(
            f"robot: unknown robot {name!r}; valid robots: {', '.join(_CATALOGUE)}"
        ) from None
    try:
        robot = factory(**params)
    except TypeError as exc:
        raise ConfigError(f"robot: bad parameters for {name!r}: {exc}") from None
    robot.validate()
    return robot
