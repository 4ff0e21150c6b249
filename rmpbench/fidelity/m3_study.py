"""The M3 study: closed-loop tracking of the paper's two paths with each M3 reading, E47 and
the paper's other methods, timed, and the ranking of the methods against Tables II and V."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rmpbench.errors import ConfigError
from rmpbench.fidelity.readings import M3_DENOMINATORS, M3_READINGS, reading_solver
from rmpbench.paper import PAPER
from rmpbench.quick import quick_scenario
from rmpbench.scenario import Scenario, load_scenario
from rmpbench.tracking import Trajectory, track

#: The methods timed for the ranking besides the readings (the paper's other five).
OTHERS = ("94LVI", "E47", "M4", "M5", "M6")
#: Everything the study tracks: the readings, then the other methods.
METHODS = (*M3_READINGS, *OTHERS)
PAPER_PATHS = ("four_petals", "five_star")
PRESETS = ("paper", "high")


def _track(sc: Scenario, method: str, preset: str, max_steps: int | None) -> Trajectory:
    solver = reading_solver(method) if method in M3_READINGS else method
    return track(sc, solver, preset=preset, max_steps=max_steps)


#: Short runs are repeated beyond ``repeats`` until this much time [s] has been timed (or
#: :data:`MAX_RUNS` runs): a millisecond run is at the mercy of whatever else runs.
MIN_TIMED = 1.0
MAX_RUNS = 41


def _timed(sc: Scenario, method: str, preset: str, repeats: int) -> tuple[Trajectory, float, int]:
    """Warm up with a 20-step run (compiles, or loads from numba's cache), then ``repeats``
    full runs, more while they add up to under :data:`MIN_TIMED`; the last trajectory, the
    median time [s] and the number of timed runs."""
    _track(sc, method, preset, 20)
    times, traj = [], None
    while len(times) < repeats or (sum(times) < MIN_TIMED and len(times) < MAX_RUNS):
        traj = _track(sc, method, preset, None)
        times.append(traj.total_time)
    return traj, float(np.median(times)), len(times)


def m3_readings(
    quick: bool = False,
    *,
    repeats: int = 3,
    presets=PRESETS,
    paths=PAPER_PATHS,
    methods=METHODS,
    progress=None,
) -> pd.DataFrame:
    """Closed-loop tracking of ``paths`` (the paper's four_petals and five_star; τ = 1 ms;
    quick: rmpbench.quick) at
    presets "paper" and "high" with ``methods``: each M3 reading, E47 and the paper's other
    methods (any of them, E47 among them: the times are read against E47's).

    One row per (scenario, preset, method): kind ("reading" or "method"), denominator (of
    ρ, for a reading), total_iterations, iterations_mean, failed_steps, time_s (median of
    ``repeats`` runs after a warm-up, more for short runs: see :data:`MIN_TIMED`), runs (how
    many were timed), time_vs_E47 (time over E47's on the same path and
    preset), drift_norm ‖θ(T) − θ(0)‖ [rad] and max_position_error [m].

    Raises:
        ValueError: ``methods`` names one that is neither a reading nor in :data:`OTHERS`,
            or lacks E47.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown or "E47" not in methods:
        raise ConfigError(f"methods: expected E47 and any of {list(METHODS)}, got {list(methods)}")
    rows = []
    for name in paths:
        sc = quick_scenario(load_scenario(name)) if quick else load_scenario(name)
        for preset in presets:
            block = []
            for method in methods:
                if progress:
                    progress(f"{name} {preset} {method}")
                traj, seconds, runs = _timed(sc, method, preset, repeats)
                m = traj.metrics()
                block.append(
                    {
                        "scenario": name,
                        "tau_ms": 1e3 * sc.tau,
                        "preset": preset,
                        "method": method,
                        "kind": "reading" if method in M3_READINGS else "method",
                        "denominator": M3_DENOMINATORS.get(method, ""),
                        "total_iterations": int(np.sum(traj.iterations[traj.iterations >= 0])),
                        "iterations_mean": m["iterations_mean"],
                        "failed_steps": m["failed_steps"],
                        "time_s": seconds,
                        "runs": runs,
                        "drift_norm": m["drift_norm"],
                        "max_position_error": m["max_position_error"],
                    }
                )
            e47 = next(r["time_s"] for r in block if r["method"] == "E47")
            for r in block:
                r["time_vs_E47"] = r["time_s"] / e47
            rows += block
    return pd.DataFrame(rows)


def paper_times() -> dict[str, dict[str, float]]:
    """The paper's mean compute time [s] per method: Table II (four_petals), Table V
    (five_star)."""
    return {
        name: {method: float(np.mean(runs)) for method, runs in PAPER[name][0].items()}
        for name in PAPER_PATHS
    }


def _order(times: dict[str, float]) -> list[str]:
    return sorted(times, key=lambda k: times[k])


def m3_ranking(df: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, preset, reading): the six methods' order by time with that reading in
    M3's place, M3's rank in it (1 = fastest), M3's time over E47's, and the paper's."""
    paper = paper_times()
    rows = []
    for (name, preset), block in df.groupby(["scenario", "preset"], sort=False):
        t = dict(zip(block.method, block.time_s, strict=True))
        ref = paper[name]
        ref_order = _order(ref)
        for reading in M3_READINGS:
            if reading not in t:
                continue
            times = {m: t[m] for m in OTHERS if m in t} | {"M3": t[reading]}
            order = _order(times)
            rows.append(
                {
                    "scenario": name,
                    "preset": preset,
                    "reading": reading,
                    "M3_rank": order.index("M3") + 1,
                    "paper_M3_rank": ref_order.index("M3") + 1,
                    "M3_vs_E47": times["M3"] / times["E47"],
                    "paper_M3_vs_E47": ref["M3"] / ref["E47"],
                    "order": " < ".join(order),
                    "paper_order": " < ".join(ref_order),
                    "same_order": order == ref_order,
                }
            )
    return pd.DataFrame(rows)


#: A reading reproduces the paper when M3 takes the paper's place in the ranking on both
#: paths and its time over E47's is within this factor of the paper's on both.
RATIO_FACTOR = 2.0


def m3_conclusion(df: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Per preset: the readings that reproduce the paper (see :data:`RATIO_FACTOR`), those
    that put M3 in the paper's place on both paths, and the one whose M3/E47 ratios are
    closest to the paper's (mean |log ratio| over the paths)."""
    rank = m3_ranking(df)
    out = {}
    for preset, block in rank.groupby("preset", sort=False):
        ok, distance = [], {}
        for reading, sub in block.groupby("reading", sort=False):
            log_err = np.abs(np.log(sub.M3_vs_E47 / sub.paper_M3_vs_E47))
            distance[reading] = float(np.mean(log_err))
            if (sub.M3_rank == sub.paper_M3_rank).all() and (log_err <= np.log(RATIO_FACTOR)).all():
                ok.append(reading)
        last = [
            r
            for r, sub in block.groupby("reading", sort=False)
            if (sub.M3_rank == sub.paper_M3_rank).all()
        ]
        out[preset] = {
            "reproduces": ok,
            "rank_as_paper": last,
            "closest": min(distance, key=lambda k: distance[k]),
            "distance": distance,
        }
    return out
