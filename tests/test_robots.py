"""FK and Jacobian against finite differences and against roboticstoolbox-python."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench import robots


@pytest.fixture(scope="module")
def rtb():
    """roboticstoolbox-python (the peer library); only the tests that use it skip without it."""
    return pytest.importorskip("roboticstoolbox")


@pytest.fixture(scope="module")
def SE3():
    return pytest.importorskip("spatialmath").SE3


@pytest.mark.parametrize("robot", [robots.puma560(), robots.panda(), robots.planar(7)])
def test_jacobian_matches_central_differences(robot):
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(50):
        q = rng.uniform(robot.q_min, robot.q_max)
        J = robot.jacobian(q)
        fd = np.column_stack(
            [(robot.fk(q + h * e) - robot.fk(q - h * e)) / (2 * h) for e in np.eye(robot.n)]
        )
        assert np.max(np.abs(J - fd)) <= 1e-7


def test_puma560_matches_robotics_toolbox(rtb, SE3):
    ours = robots.puma560()
    theirs = rtb.models.DH.Puma560()
    theirs.tool = SE3(0, 0, 0.05625)
    pedestal = np.array([0.0, 0.0, theirs.links[0].d])  # 0.67183 m, along z0
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.uniform(ours.q_min, ours.q_max)
        pos, J = ours.fk_jacobian(q)
        assert np.max(np.abs(pos + pedestal - theirs.fkine(q).t)) <= 1e-9
        assert np.max(np.abs(J - theirs.jacob0(q)[:3])) <= 1e-9


def test_panda_matches_robotics_toolbox(rtb, SE3):
    ours = robots.panda()
    theirs = rtb.models.DH.Panda()
    theirs.tool = SE3()  # the flange, no gripper
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = rng.uniform(ours.q_min, ours.q_max)
        pos, J = ours.fk_jacobian(q)
        assert np.max(np.abs(pos - theirs.fkine(q).t)) <= 1e-9
        assert np.max(np.abs(J - theirs.jacob0(q)[:3])) <= 1e-9


def test_planar_arm_closed_form():
    arm = robots.planar(4, length=1.0)
    q = np.array([0.3, -0.2, 0.5, 0.1])
    angles = np.cumsum(q)
    expected = 0.25 * np.array([np.cos(angles).sum(), np.sin(angles).sum()])
    assert np.allclose(arm.fk(q), expected, atol=1e-14)


def test_puma_without_flange_is_not_redundant_for_position():
    q = robots.puma560().q0
    assert np.allclose(robots.puma560(d6=0.0).jacobian(q)[:, 3:], 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(robots.puma560().jacobian(q)[:, 3:5]) > 0


def test_bad_robot_input():
    with pytest.raises(ValueError, match="unknown robot 'ur5'"):
        robots.get("ur5")
    with pytest.raises(ValueError, match="q: expected shape"):
        robots.puma560().fk(np.zeros(5))
    with pytest.raises(ValueError, match="n: a planar arm"):
        robots.planar(2)
