"""The bench's time–accuracy front: every compiled-tier solver at several accuracies on one
stream, per-QP ns (warm) against ‖x − x*‖∞ (worst and p99).

The points are those of the run profile's [front] (solvers/run/default.toml), made by
:func:`rmpbench.run_config.solver_front_points` as for a run: the PLPE methods at each tol
(at the bench's preset), every other solver at each preset.
"""

from __future__ import annotations

from typing import Any

from rmpbench.bench.measure import PRESET, bench_stream
from rmpbench.registry import get_solver
from rmpbench.run import normalised
from rmpbench.run_config import solver_front_points
from rmpbench.stream import SubproblemStream
from rmpbench.words import Tier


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
        for point in solver_front_points(solver, front):
            point = normalised(point, solver, PRESET)
            if point in seen:
                continue
            seen.add(point)
            progress(f"front: {solver} {point.label or 'preset ' + PRESET}")
            row = bench_stream(
                stream,
                solver,
                warm=True,
                tier=Tier.COMPILED,
                preset=point.preset(PRESET),
                settings=point.solver_settings(),
                slow_cap=cap,
            )
            rows.append({**row, "point": point.label, "family": str(get_solver(solver).family)})
    return rows
