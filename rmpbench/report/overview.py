"""The report's first screen: per timing tier, which solver wins where, and across all.

For each tier the overview pivots the per-step time of every solver (rows) over every
scenario (columns), with the cross-validation success rate, and ranks the solvers by the
shifted geometric mean of their per-step time over all scenarios, relative to the best of
the tier (qpbenchmark's convention: shift, and a scenario a solver did not track cleanly is
charged the failure time). A ranking never crosses tiers.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.metrics import shifted_geometric_mean
from rmpbench.report.tables import one_host

TIERS = ("compiled", "solver-internal", "python-api")
#: µs per step charged to a scenario that a solver did not track cleanly.
FAIL_US = 1e5
#: shift of the shifted geometric mean [µs].
SHIFT_US = 1.0


def short_name(scenario: str) -> str:
    """A column header for a scenario ("four_petals_joint5_limit" → "4p j5")."""
    out = scenario.replace("four_petals", "4p").replace("five_star", "5★")
    out = out.replace("_joint5_limit", " j5").replace("_no_drift_criterion", " λ=0")
    return out.replace("_fast", " fast").replace("_", " ")


def tier_overview(timing: pd.DataFrame, tracking: pd.DataFrame, xval: pd.DataFrame, tier: str):
    """(table, ranking) of one tier: µs per step per scenario, the SGM ratio to the best
    solver of the tier, and the mean cross-validation success rate."""
    t = one_host(timing[timing.tier == tier])
    if t.empty:
        return pd.DataFrame(), pd.DataFrame()
    clean = {}
    if not tracking.empty:
        tr = tracking[tracking.tier == ("python-api" if tier == "solver-internal" else tier)]
        if "host" in t and "host" in tr:
            tr = tr[tr.host.isin(t.host.unique())]
        clean = {(r.scenario, r.solver): r.status == "ok" for r in tr.itertuples()}
    pivot = t.pivot(index="solver", columns="scenario", values="us_per_step")
    charged = pivot.copy()
    for sc in pivot.columns:
        for solver in pivot.index:
            if not clean.get((sc, solver), True) or not np.isfinite(pivot.loc[solver, sc]):
                charged.loc[solver, sc] = FAIL_US
    sgm = pd.Series(
        {
            s: shifted_geometric_mean(charged.loc[s].dropna() * 1e-6, SHIFT_US * 1e-6) * 1e6
            for s in charged.index
        }
    )
    ranking = pd.DataFrame({"solver": sgm.index, "sgm_us": sgm.values})
    ranking["× best"] = ranking["sgm_us"] / ranking["sgm_us"].min()
    ranking["clean"] = [
        int(sum(clean.get((sc, s), True) for sc in pivot.columns)) for s in ranking.solver
    ]
    if not xval.empty:
        success = xval.groupby("solver")["success_rate"].mean()
        ranking["success"] = ranking.solver.map(success)
    ranking = ranking.sort_values("sgm_us").reset_index(drop=True)
    cells = pivot.loc[ranking.solver]
    for sc in cells.columns:
        cells[sc] = [_cell(cells.loc[s, sc], clean.get((sc, s), True)) for s in cells.index]
    cells.columns = [short_name(c) for c in cells.columns]
    table = cells.reset_index()
    table["SGM µs/step"] = [f"{v:.3g}" for v in ranking["sgm_us"]]
    table["× best"] = [f"{v:.3g}" for v in ranking["× best"]]
    if "success" in ranking:
        table["xval success"] = [f"{v:.0%}" if np.isfinite(v) else "–" for v in ranking.success]
    return table, ranking


def _cell(us: float, clean: bool) -> str:
    if not np.isfinite(us):
        return "–"
    return f"{us:.3g}" + ("" if clean else " ✗")


def headline(rankings: dict[str, pd.DataFrame]) -> list[str]:
    """One sentence per tier, from the rankings: the fastest solver and the runners-up."""
    lines = []
    for tier in TIERS:
        r = rankings.get(tier)
        if r is None or r.empty:
            continue
        best = r.iloc[0]
        rest = ", ".join(f"{x.solver} ×{x['× best']:.2g}" for _, x in r.iloc[1:4].iterrows())
        lines.append(
            f"- **{tier}**: fastest over all scenarios `{best.solver}` "
            f"({best.sgm_us:.3g} µs per step, shifted geometric mean)"
            + (f"; then {rest}" if rest else "")
            + "."
        )
    return lines
