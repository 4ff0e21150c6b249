"""Robot models: DH chains with compiled FK and position Jacobian."""

from __future__ import annotations

from rmpbench.robots.chain import Robot
from rmpbench.robots.models import available_robots, get, panda, planar, puma560

__all__ = ["Robot", "available_robots", "get", "panda", "planar", "puma560"]
