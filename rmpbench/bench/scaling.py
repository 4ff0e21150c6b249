"""The bench's scaling study: closed-loop µs per step of a planar n-link arm against n."""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpbench.bench.measure import PRESET
from rmpbench.registry import get_solver
from rmpbench.scenario import parse_scenario
from rmpbench.tracking import track
from rmpbench.words import Tier

COMPILED, PYTHON_API = Tier.COMPILED, Tier.PYTHON_API


def planar_scenario(n: int, T: float = 15.0, tau: float = 1e-3):
    """The scaling scenario: a planar n-link arm tracing a 0.1 m circle."""
    raw = {
        "scenario": {"T": T, "tau": tau, "lambda": 4.0},
        "robot": {"name": "planar", "params": {"n": n}},
        "path": {"kind": "circle", "size": 0.1, "plane": "xy"},
    }
    return parse_scenario(raw, f"planar{n} (built in rmpbench.bench)", f"planar{n}_circle")


def bench_scaling(sizes, solvers, steps: int, budget: float) -> list[dict[str, Any]]:
    """Closed-loop µs per step against n, each solver in its own tier (compiled where it has
    a kernel, else python-api); a solver over ``budget`` seconds at one size is not run at
    larger sizes (and the row says so)."""
    rows = []
    skipped: dict[str, int] = {}
    for n in sizes:
        sc = planar_scenario(n)
        for name in solvers:
            tier = COMPILED if getattr(get_solver(name), "has_kernel", False) else PYTHON_API
            row = {"n": n, "solver": name, "tier": tier}
            if name in skipped:
                rows.append(
                    {
                        **row,
                        "us_per_step": None,
                        "note": f"over {budget:g} s at n = {skipped[name]}",
                    }
                )
                continue
            track(sc, name, preset=PRESET, tier=tier, max_steps=20)
            tr = track(sc, name, preset=PRESET, tier=tier, max_steps=steps)
            known = tr.iterations[tr.iterations >= 0]
            rows.append(
                {
                    **row,
                    "us_per_step": 1e6 * tr.total_time / tr.steps,
                    "iterations_mean": float(known.mean()) if known.size else None,
                    "steps": tr.steps,
                    "failed_steps": tr.n_failed_steps,
                    "note": "",
                }
            )
            if tr.total_time > budget:
                skipped[name] = n
    return rows


def fit_exponents(rows) -> dict[str, float]:
    """Least-squares slope of log(µs per step) against log(n), per solver, over the sizes at
    which every step was solved."""
    out = {}
    for name in dict.fromkeys(r["solver"] for r in rows):
        pts = [
            (r["n"], r["us_per_step"])
            for r in rows
            if r["solver"] == name and r["us_per_step"] and not r.get("failed_steps")
        ]
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            out[name] = float(np.polyfit(x, y, 1)[0])
    return out
