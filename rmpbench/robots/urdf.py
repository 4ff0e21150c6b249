"""Robots from URDF: the serial chain between two links, parsed with yourdfpy.

The joints from the ``base`` link to the ``tip`` link become the chain of
:mod:`rmpbench.robots.kinematics`: fixed joints are folded into the next origin (or the tip
transform), and each revolute, continuous or prismatic joint about a unit axis a is brought
to the z axis by a rotation Q with Q e_z = a (Rot(a, q) = Q Rz(q) Qᵀ): Q is folded into its
origin and Qᵀ into the next. Q is a signed permutation when a is a signed coordinate axis,
so such chains keep their entries exact. The task is the position of the tip link's origin,
or of a point ``tip_xyz`` [m] fixed in the tip link.

Joint limits (position [rad or m], velocity [rad/s or m/s]) come from each joint's
``<limit>``; a limit the URDF does not give (a continuous joint, a velocity of 0) must be
given by the caller.
"""

from __future__ import annotations

import io

import numpy as np

from rmpbench.errors import ConfigError
from rmpbench.robots.chain import JOINT_ARRAYS, Robot

#: URDF joint types the chain takes, and whether each is prismatic.
_MOVING = {"revolute": False, "continuous": False, "prismatic": True}


def _parse(text: bytes | str, where: str):
    """The yourdfpy model of a URDF text, without meshes or scene graphs. The text must be
    well-formed XML (yourdfpy alone would recover from a broken document, e.g. a cut one)."""
    import yourdfpy
    from lxml import etree

    data = text.encode() if isinstance(text, str) else text
    try:
        etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise ConfigError(f"{where}: not a readable URDF: not well-formed XML: {exc}") from None
    try:
        model = yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises lxml's and its own errors
        raise ConfigError(f"{where}: not a readable URDF: {exc}") from None
    if model is None or model.robot is None:
        raise ConfigError(f"{where}: not a readable URDF (no <robot> element)")
    return model.robot


def _joints(robot, where: str, base: str, tip: str) -> list:
    """The joints from link ``base`` to link ``tip``, in order."""
    links = {link.name for link in robot.links}
    for key, name in (("base", base), ("tip", tip)):
        if name not in links:
            raise ConfigError(
                f"{where}: no link named {name!r} ({key}); links: {', '.join(sorted(links))}"
            )
    parent_joint = {j.child: j for j in robot.joints}
    chain, link = [], tip
    while link != base:
        joint = parent_joint.get(link)
        if joint is None:
            raise ConfigError(
                f"{where}: link {tip!r} (tip) is not below link {base!r} (base): the chain "
                f"up from the tip ends at link {link!r}"
            )
        chain.append(joint)
        link = joint.parent
    chain.reverse()
    for joint in chain:
        if joint.type != "fixed" and joint.type not in _MOVING:
            raise ConfigError(
                f"{where}: joint {joint.name!r} between {base!r} and {tip!r} is "
                f"{joint.type!r}; the chain takes revolute, continuous, prismatic and fixed "
                "joints"
            )
        if joint.mimic is not None:
            raise ConfigError(
                f"{where}: joint {joint.name!r} mimics {joint.mimic.joint!r}; the chain "
                "takes independent joints only"
            )
    if not any(j.type in _MOVING for j in chain):
        raise ConfigError(f"{where}: no moving joint between {base!r} and {tip!r}")
    return chain


def _to_z(axis: np.ndarray, where: str, name: str) -> np.ndarray:
    """A rotation Q with Q e_z = axis/|axis|, a signed permutation for a coordinate axis."""
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm == 0.0:
        raise ConfigError(f"{where}: joint {name!r} has axis {axis.tolist()}, not a direction")
    z = axis / norm
    if z[0] == 0.0 and z[1] == 0.0:
        return np.eye(3) if z[2] > 0.0 else np.diag([1.0, -1.0, -1.0])
    k = int(np.argmin(np.abs(z)))  # the coordinate axis least along z
    x = np.cross(np.eye(3)[k], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _limit(joint, where: str) -> tuple[float, float, float]:
    """(lower, upper, velocity) of a joint's <limit>, NaN where the URDF gives none."""
    lim = joint.limit
    lo = hi = vel = np.nan
    if lim is not None:
        if joint.type != "continuous" and lim.lower is not None and lim.upper is not None:
            lo, hi = float(lim.lower), float(lim.upper)
        if lim.velocity is not None and float(lim.velocity) > 0.0:
            vel = float(lim.velocity)
    return lo, hi, vel


def _transforms(chain: list, where: str, tip_xyz: np.ndarray):
    """Fixed rotations (n+1, 3, 3), translations (n+1, 3), prismatic flags and limits."""
    rot, trans, prismatic, limits, names = [], [], [], [], []
    acc = np.eye(4)  # from the last moving joint's (z-aligned) frame to the current link
    for joint in chain:
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
        acc = acc @ origin
        if joint.type == "fixed":
            continue
        axis = np.array([0.0, 0.0, 1.0]) if joint.axis is None else np.asarray(joint.axis)
        Q = _to_z(np.asarray(axis, float), where, joint.name)
        rot.append(acc[:3, :3] @ Q)
        trans.append(acc[:3, 3].copy())
        prismatic.append(_MOVING[joint.type])
        limits.append(_limit(joint, where))
        names.append(joint.name)
        acc = np.eye(4)
        acc[:3, :3] = Q.T
    tip = acc.copy()
    tip[:3, 3] = acc[:3, :3] @ tip_xyz + acc[:3, 3]
    rot.append(tip[:3, :3])
    trans.append(tip[:3, 3])
    return np.array(rot), np.array(trans), np.array(prismatic), np.array(limits), names


def _limits(where: str, names: list[str], table: np.ndarray, overrides: dict) -> dict:
    """q_min, q_max, qd_min, qd_max, q0 from the URDF and ``overrides`` (every value
    finite; q0 defaults to the middle of the position limits)."""
    out = {
        "q_min": table[:, 0],
        "q_max": table[:, 1],
        "qd_min": -table[:, 2],
        "qd_max": table[:, 2],
    }
    for key, value in overrides.items():
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (len(names),):
            raise ConfigError(f"{key}: expected {len(names)} values, got shape {arr.shape}")
        out[key] = arr
    for key in ("q_min", "q_max", "qd_min", "qd_max"):
        missing = [names[i] for i in np.flatnonzero(~np.isfinite(out[key]))]
        if missing:
            raise ConfigError(
                f"{where}: joint(s) {', '.join(missing)} have no {key} in the URDF (a "
                f"continuous joint, or velocity 0): give {key} in the [robot] table"
            )
    out.setdefault("q0", 0.5 * (out["q_min"] + out["q_max"]))
    return out


def urdf_robot(
    text: bytes | str,
    where: str,
    base: str,
    tip: str,
    *,
    tip_xyz=(0.0, 0.0, 0.0),
    name: str | None = None,
    **limits,
) -> Robot:
    """The :class:`Robot` of the chain from link ``base`` to link ``tip`` of a URDF text.

    Args:
        text: the URDF document; where: its file, for messages.
        base, tip: link names; tip_xyz: the task point in the tip link's frame [m].
        name: the robot's name (default: the URDF's robot name).
        limits: q_min, q_max, qd_min, qd_max, q0 overriding the URDF's (n values each).

    Raises:
        ConfigError: a malformed URDF, an unknown link, a tip not below the base, a joint
            the chain cannot take (floating, planar, mimic), a missing limit, bad limits.
    """
    unknown = set(limits) - set(JOINT_ARRAYS)
    if unknown:
        raise ConfigError(f"{sorted(unknown)}: not limits of a robot ({', '.join(JOINT_ARRAYS)})")
    offset = np.asarray(tip_xyz, dtype=np.float64)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ConfigError(f"tip_xyz: expected 3 finite values [m], got {tip_xyz!r}")
    model = _parse(text, where)
    chain = _joints(model, where, base, tip)
    rot, trans, prismatic, table, names = _transforms(chain, where, offset)
    robot = Robot(
        name=name or model.name,
        rotations=rot,
        translations=trans,
        prismatic=prismatic,
        axes=np.array([0, 1, 2]),
        **_limits(where, names, table, limits),
    )
    try:
        robot.validate()
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return robot
