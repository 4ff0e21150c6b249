"""Grid points (rmpbench.grid): parsing, checking, and what a point changes."""

from __future__ import annotations

import pytest

from rmpbench.grid import GridError, Point, parse_grid, points
from rmpbench.scenario import scenario_source


def test_grid_values_are_typed_and_bad_axes_name_the_problem():
    grid = parse_grid(["lam=0,2,4", "robot.n=4,6", "max_iter=100", "preset=paper,high"])
    assert grid == {
        "lam": [0.0, 2.0, 4.0],
        "robot.n": [4, 6],
        "max_iter": [100],
        "preset": ["paper", "high"],
    }
    assert all(isinstance(v, int) for v in grid["robot.n"])
    for bad, needle in (
        ("moon=1", "unknown parameter 'moon'"),
        ("lam=", "lam has no values"),
        ("lam=a,b", "is not a number"),
        ("lam", "is not NAME=V1,V2"),
        ("tau=0.1,0.1", "repeats a value"),
    ):
        with pytest.raises(ValueError, match=needle):
            parse_grid([bad])


def test_a_point_changes_the_scenario_and_the_robot_and_nothing_else():
    source = scenario_source("four_petals")
    base = source.load()
    point = Point.of(lam=2, kappa=10, tol=1e-6, preset="high")
    sc = point.scenario(source)
    assert (sc.lam, sc.kappa) == (2.0, 10.0)
    assert (sc.T, sc.tau, sc.nu) == (base.T, base.tau, base.nu)
    assert point.solver_settings() == {"tol": 1e-6}
    assert point.preset("paper") == "high" and Point().preset("paper") == "paper"
    assert point.scenario_part() == Point.of(lam=2, kappa=10)
    with pytest.raises(ValueError, match="bad parameters for 'puma560'"):  # puma560 has no n
        Point.of(robot_n=5).scenario(source)


def test_points_are_the_product_in_grid_order_with_unambiguous_key_parts():
    grid = {"lam": [0.0, 4.0], "preset": ["paper", "high"]}
    got = [p.key_parts for p in points(grid)]
    assert got == [
        ("lam=0.0", "preset=paper"),
        ("lam=0.0", "preset=high"),
        ("lam=4.0", "preset=paper"),
        ("lam=4.0", "preset=high"),
    ]
    assert points({}) == [Point()] and not Point()
    assert Point.of(preset="high", tol=1e-3).without("preset", "high") == Point.of(tol=1e-3)


@pytest.mark.parametrize(
    ("name", "values", "needle"),
    [
        ("robot.n/../x", [4], "letters, digits and single underscores"),
        ("robot.a__b", [4], "letters, digits and single underscores"),
        ("lam", 3, "must be a list of values"),
        ("lam", [float("inf")], "is not a finite number"),
        ("max_iter", [2.5], "is not an integer"),
        ("preset", [""], "is not a preset name"),
    ],
)
def test_an_axis_that_cannot_be_run_is_refused(name, values, needle):
    from rmpbench.grid import check_axis

    with pytest.raises(GridError, match=needle):
        check_axis(name, values)
