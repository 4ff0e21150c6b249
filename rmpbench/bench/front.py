"""The bench's time–accuracy front: every compiled-tier solver at several accuracies on one
stream, per-QP ns (warm) against ‖x − x*‖∞ (worst and p99).

The points are those of the run profile's [front] (solvers/run/default.toml): the PLPE
methods at each tol (at the bench's preset), every other solver at each preset.
"""

from __future__ import annotations

from typing import Any

from rmpbench.bench.measure import PRESET, bench_stream
from rmpbench.grid import Point
from rmpbench.registry import get_solver
from rmpbench.run import normalised
from rmpbench.stream import SubproblemStream
from rmpbench.words import Family, Tier


def front_points_of(solver: str, front: dict[str, Any]) -> list[Point]:
    """The points of ``solver`` on the front: tol for a PLPE method, else the presets."""
    if get_solver(solver).family == Family.PLPE:
        return [Point.of(tol=t) for t in front.get("plpe_tol", [])]
    return [Point.of(preset=p) for p in front.get("presets", [])]


def bench_front(
    stream: SubproblemStream,
    solvers: list[str],
    front: dict[str, Any],
    *,
    cap: int,
    progress=print,
) -> list[dict[str, Any]]:
    """One row per (solver, point): bench_stream's row (warm, compiled tier) with the point,
    each point once (a point equal to the bench's preset is that preset's row)."""
    rows = []
    for solver in solvers:
        seen = set()
        for point in front_points_of(solver, front):
            point = normalised(point, solver, PRESET)
            if point in seen:
                continue
            seen.add(point)
            progress(f"front: {solver} {point.label or 'preset ' + PRESET}")
            row = bench_stream(stream, solver, warm=True, tier=Tier.COMPILED,
                               preset=point.preset(PRESET), settings=point.solver_settings(),
                               slow_cap=cap)  # fmt: skip
            rows.append({**row, "point": point.label, "family": str(get_solver(solver).family)})
    return rows
