"""Robot models: serial chains (from DH rows or a URDF) with compiled FK and position
Jacobian."""

from __future__ import annotations

from rmpbench.robots.chain import Robot
from rmpbench.robots.models import available_robots, get, panda, planar, puma560
from rmpbench.robots.urdf import urdf_robot

__all__ = ["Robot", "available_robots", "get", "panda", "planar", "puma560", "urdf_robot"]
