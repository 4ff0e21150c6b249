"""Grid points: the parameters one case of a run or a sweep changes, and their parsing.

A :class:`Point` is a small, ordered, hashable set of ``NAME=value`` pairs:

- scenario parameters ``lam`` (λ, eq. (4)), ``tau`` (τ [s]), ``T`` [s], ``kappa`` (κ [1/s]),
  ``nu`` (ν [1/s], eq. (9));
- solver settings ``tol`` and ``max_iter``, passed to the solver of the case (they must be
  settings that solver takes: a sweep checks it before any case runs);
- ``preset``, the accuracy preset of the case;
- robot parameters ``robot.NAME`` (the robot's ``params``, e.g. ``robot.n`` of the planar
  arm).

The empty point is the run's own settings. A grid is ``{NAME: [values]}``; its points are
the Cartesian product, in the grid's order.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from rmpbench.errors import ConfigError
from rmpbench.scenario import Scenario, ScenarioSource, parse_scenario

#: Scenario parameters of a grid and their keys in a scenario file's [scenario] table.
SCENARIO_PARAMS = {"lam": "lambda", "tau": "tau", "T": "T", "kappa": "kappa", "nu": "nu"}
#: Solver settings of a grid and their types.
SOLVER_PARAMS = {"tol": float, "max_iter": int}
#: Characters a robot parameter's name may hold (it becomes part of file names).
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


class GridError(ConfigError):
    """A grid, a point or a value that cannot be run (the message names it)."""


def valid_params() -> str:
    """The parameters a grid may hold, for messages."""
    return ", ".join([*SCENARIO_PARAMS, *SOLVER_PARAMS, "preset", "robot.NAME"])


def _check_name(name: str) -> None:
    if name in SCENARIO_PARAMS or name in SOLVER_PARAMS or name == "preset":
        return
    if name.startswith("robot."):
        rest = name[6:]
        if rest and set(rest) <= _NAME_CHARS and "__" not in rest:
            return
        raise GridError(
            f"grid: {name!r}: a robot parameter's name is letters, digits and single "
            "underscores (robot.n, robot.d6)"
        )
    raise GridError(f"grid: unknown parameter {name!r}; valid: {valid_params()}")


def value_of(name: str, text: Any) -> Any:
    """A grid value of parameter ``name`` from its text (or TOML value), checked: a number
    that is finite and of the parameter's kind, or a preset name."""
    if name == "preset":
        if not isinstance(text, str) or not text.strip():
            raise GridError(f"grid: preset = {text!r} is not a preset name")
        return text.strip()
    if isinstance(text, bool) or not isinstance(text, int | float | str):
        raise GridError(f"grid: {name} = {text!r} is not a number")
    try:
        number = float(text)
    except ValueError:
        raise GridError(f"grid: {name} = {text!r} is not a number") from None
    if not math.isfinite(number):
        raise GridError(f"grid: {name} = {text!r} is not a finite number")
    integral = (name in SOLVER_PARAMS and SOLVER_PARAMS[name] is int) or name.startswith("robot.")
    if name in SOLVER_PARAMS and SOLVER_PARAMS[name] is int and number != int(number):
        raise GridError(f"grid: {name} = {text!r} is not an integer")
    if integral and number == int(number) and abs(number) < 2**53:
        return int(number)
    return number


def check_axis(name: str, values: Any) -> list:
    """The values of one grid axis, checked and converted."""
    _check_name(name)
    if isinstance(values, str | bytes) or not isinstance(values, list | tuple):
        raise GridError(f"grid: {name} must be a list of values, got {values!r}")
    if not values:
        raise GridError(f"grid: {name} has no values")
    out = [value_of(name, v) for v in values]
    if len(set(map(repr, out))) != len(out):
        raise GridError(f"grid: {name} repeats a value ({list(values)!r})")
    return out


def parse_grid(items: Iterable[str]) -> dict[str, list]:
    """``["lam=0,2,4", "tau=0.01,0.02"]`` → {"lam": [0, 2, 4], "tau": [0.01, 0.02]}.

    Raises:
        GridError: no "=", an unknown parameter, a parameter given twice, an empty or
            non-numeric value.
    """
    grid: dict[str, list] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise GridError(f"grid: {item!r} is not NAME=V1,V2,...")
        if name in grid:
            raise GridError(
                f"grid: {name} is given twice ({name}={','.join(map(str, grid[name]))} and "
                f"{item!r}); give all its values once: --grid {name}=V1,V2,..."
            )
        grid[name] = check_axis(name, [v.strip() for v in values.split(",") if v.strip()])
    return grid


def _text(value: Any) -> str:
    return value if isinstance(value, str) else repr(value)


@dataclass(frozen=True)
class Point:
    """One grid point: ``NAME=value`` pairs in the grid's order (empty: the run's own)."""

    items: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def of(cls, **values: Any) -> Point:
        """A point from keyword values (``Point.of(tol=1e-6)``); "robot_n" is robot.n."""
        items = []
        for name, value in values.items():
            name = "robot." + name[6:] if name.startswith("robot_") else name
            _check_name(name)
            items.append((name, value_of(name, value)))
        return cls(tuple(items))

    def __bool__(self) -> bool:
        return bool(self.items)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.items)

    @property
    def label(self) -> str:
        """``"lam=2, tol=1e-06"`` ("" for the empty point)."""
        return ", ".join(f"{k}={_text(v)}" for k, v in self.items)

    @property
    def key_parts(self) -> tuple[str, ...]:
        """The point's parts of a case key (each ``NAME=value``)."""
        return tuple(f"{k}={_text(v)}" for k, v in self.items)

    def preset(self, default: str) -> str:
        """The case's preset: the point's, else ``default``."""
        return str(self.as_dict().get("preset", default))

    def solver_settings(self) -> dict[str, Any]:
        """The solver settings of the point (``tol``, ``max_iter``)."""
        return {k: v for k, v in self.items if k in SOLVER_PARAMS}

    def scenario_part(self) -> Point:
        """The part that changes the scenario (scenario and robot parameters): the cases of
        two points with the same scenario part share one subproblem stream."""
        return Point(tuple((k, v) for k, v in self.items if k in SCENARIO_PARAMS or "." in k))

    def without(self, name: str, value: Any) -> Point:
        """The point without ``name`` when it equals ``value`` (a run's own preset)."""
        return Point(tuple((k, v) for k, v in self.items if not (k == name and v == value)))

    def scenario(self, source: ScenarioSource) -> Scenario:
        """The scenario of ``source`` with the point's scenario and robot parameters."""
        if not self.scenario_part():
            return source.load()
        raw = source.raw()
        head = raw.setdefault("scenario", {})
        robot = raw.setdefault("robot", {})
        if not isinstance(head, dict) or not isinstance(robot, dict):
            raise GridError(f"{source.where}: [scenario] and [robot] must be tables")
        for name, value in self.items:
            if name in SCENARIO_PARAMS:
                head[SCENARIO_PARAMS[name]] = value
            elif name.startswith("robot."):
                params = robot.setdefault("params", {})
                if not isinstance(params, dict):
                    raise GridError(f"{source.where}: [robot] params must be a table")
                params[name[6:]] = value
        return parse_scenario(raw, source.where, source.name)


def points(grid: dict[str, list]) -> list[Point]:
    """Every point of ``grid``, in the grid's order (one empty point for an empty grid)."""
    names = list(grid)
    return [
        Point(tuple(zip(names, values, strict=True)))
        for values in itertools.product(*grid.values())
    ]
