"""The report's first screen: the verdict per tier, the time–accuracy front, the rankings.

Everything here renders what :mod:`rmpbench.verdict` computes from a run's tables: a
ranking charges every scenario whose answers miss the preset's success_tol (or whose closed
loop failed), and every sentence states the accuracy it holds at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from rmpbench.report.figures import short_name
from rmpbench.results import Results
from rmpbench.tables import one_host
from rmpbench.verdict import (
    FAIL_US,
    Accuracy,
    family_note,
    front_points,
    main_point,
    ranking,
    structured_floor,
    verdict_lines,
)
from rmpbench.words import TIERS


@dataclass
class Overview:
    """What the first screen shows, computed once from a run's tables."""

    accuracy: Accuracy
    rankings: dict[str, pd.DataFrame]
    verdict: list[str]
    front: pd.DataFrame
    front_scenarios: list[str]
    families: dict[str, str]
    sampled: dict[tuple[str, str, str], str]


def families_of(cases: pd.DataFrame) -> dict[str, str]:
    """solver → family, as the case records name it."""
    if cases.empty or "family" not in cases:
        return {}
    return cases.dropna(subset=["family"]).groupby("solver")["family"].first().to_dict()


def _success_tol(results: Results) -> float:
    xval = main_point(results["xval"])
    if not xval.empty and "success_tol" in xval and xval["success_tol"].notna().any():
        return float(xval["success_tol"].dropna().iloc[0])
    from rmpbench.presets import load_preset

    return load_preset(results.config.get("preset", "paper")).success_tol


def overview(results: Results) -> Overview:
    """The verdict, the rankings and the front of a run."""
    acc = Accuracy(_success_tol(results), float(results.config.get("verdict_success", 0.99)))
    timing = one_host(main_point(results["timing"]))
    tracking, xval = main_point(results["tracking"]), main_point(results["xval"])
    if "host" in timing and "host" in tracking and not timing.empty:
        tracking = tracking[tracking.host.isin(timing.host.unique())]
    rankings = {tier: ranking(timing, tracking, xval, tier, acc) for tier in TIERS}
    families = families_of(results["cases"])
    scenarios = timing["scenario"].nunique() if not timing.empty else 0
    front_sets = [s for s in results.config.get("case_sets", []) if s.get("name") == "front"]
    where = list(front_sets[0]["scenarios"]) if front_sets else results.scenarios[:1]
    front = front_points(one_host(results["timing"]), results["tracking"], results["xval"], where)
    sampled = {}
    if not timing.empty and "sampled" in timing:
        for r in timing[timing["sampled"].fillna(False).astype(bool)].itertuples():
            sampled[(r.tier, r.solver, r.scenario)] = f"{int(r.steps)} of {int(r.steps_total)}"
    return Overview(acc, rankings, verdict_lines(rankings, acc, scenarios, families), front,
                    where, families, sampled)  # fmt: skip


def ranking_table(ov: Overview, tier: str) -> pd.DataFrame:
    """One tier's ranking as a table: µs per step on each scenario (✗: charged, †: the
    loop's first steps only), the charged shifted geometric mean, × best, × floor (relative
    to the tier's ranked structured method, where there is one) and why a solver is not
    ranked."""
    r = ov.rankings.get(tier)
    if r is None or r.empty:
        return pd.DataFrame()
    scenarios = list(dict.fromkeys(sc for us in r["us"] for sc in us))
    floor = structured_floor(r[r["ranked"]], ov.families)
    rows = []
    for x in r.itertuples():
        row = {"solver": x.solver + ("ˢ" if family_note(ov.families.get(x.solver)) else "")}
        for sc in scenarios:
            us = x.us.get(sc, np.nan)
            mark = " ✗" if x.reasons.get(sc) else ""
            mark += " †" if (tier, x.solver, sc) in ov.sampled else ""
            row[short_name(sc)] = "–" if not np.isfinite(us) else f"{us:.3g}{mark}"
        row["SGM µs/step"] = f"{x.sgm_us:.3g}"
        row["× best"] = f"{x.x_best:.3g}" if np.isfinite(x.x_best) else "–"
        if np.isfinite(floor):
            row["× floor"] = f"{x.sgm_us / floor:.3g}" if x.ranked else "–"
        row["ranked"] = "yes" if x.ranked else f"no: {x.reason}"
        rows.append(row)
    return pd.DataFrame(rows)


def front_table(ov: Overview, preset: str) -> pd.DataFrame:
    """The members of each tier's time–accuracy front."""
    f = ov.front
    if f.empty:
        return pd.DataFrame()
    members = f[f["on_front"]]
    return pd.DataFrame(
        {
            "tier": members["tier"],
            "solver": members["solver"],
            "setting": [p or f"preset={preset}" for p in members["point"]],
            "µs/step (SGM)": [f"{v:.3g}" for v in members["us"]],
            "worst ‖x−x*‖∞": [f"{v:.1e}" for v in members["err_worst"]],
            "p99 ‖x−x*‖∞": [f"{v:.1e}" for v in members["err_p99"]],
            "answers within success_tol": [f"{v:.1%}" for v in members["success"]],
        }
    ).reset_index(drop=True)


def legend(ov: Overview) -> str:
    """How to read the rankings."""
    return (
        f"A scenario counts for a solver when its closed loop solved every step and at least "
        f"{ov.accuracy.share:.0%} of the scenario's stream QPs were answered within "
        f"‖x − x*‖∞ ≤ {ov.accuracy.tol:.0e} of the verified optimum; otherwise it is marked ✗ "
        f"and charged {FAIL_US:g} µs (qpbenchmark's rule: an inaccurate answer is not a fast "
        "answer). Solvers are ranked by the shifted geometric mean over the scenarios (shift "
        "1 µs); those not ranked follow, with the reason. †: the loop was projected past the "
        "run's time budget and ran its first steps only (the µs per step of those steps). "
        "ˢ: a structured method (it uses the RMP QP's diagonal H, bounds and m equality "
        "rows), labelled so that no one takes it for an off-the-shelf solver; × floor reads each "
        "solver against it."
    )
