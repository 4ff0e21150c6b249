"""Which solver, at which accuracy: rankings that charge inaccurate answers, the verdict, and
the time–accuracy front. Data in, data out (``rmpbench.report`` renders them).

**A time is worth only as much as its answer** (qpbenchmark's rule, applied per scenario):
a solver's µs per closed-loop step on a scenario counts only when

- its closed loop solved every step (tracking status "ok"), and
- at least ``threshold`` (e.g. 99 %) of the scenario's stream QPs were answered within the
  preset's ``success_tol`` of the verified optimum (cross-validation);

otherwise the scenario is marked ✗ and charged :data:`FAIL_US`. Solvers with every
scenario accepted are ranked by the shifted geometric mean of their per-step time over the
scenarios; the others follow, each with its reason. A ranking never crosses tiers or hosts.

**The front**: each solver at several accuracies (its points: tol for the PLPE methods,
the presets for the others), x = µs per step (shifted geometric mean over the front's
scenarios), y = the worst (and the p99) of ‖x − x*‖∞ over their streams. A point is on the
front when no other point is at least as fast and at least as accurate; errors below
:data:`EXACT` count as exact (their differences are rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rmpbench.metrics import shifted_geometric_mean
from rmpbench.words import TIERS, Family, Tier

#: µs per step charged to a scenario whose answers miss the accuracy (or loop failed).
FAIL_US = 1e5
#: Shift of the shifted geometric mean [µs].
SHIFT_US = 1.0
#: ‖x − x*‖∞ below which two answers are equally exact (rounding) on the front.
EXACT = 1e-14

_TIER_WORDS = {
    Tier.COMPILED: "no Python per step",
    Tier.SOLVER_INTERNAL: "by the solver's own clock",
    Tier.PYTHON_API: "through a Python API",
}


def main_point(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of the run's own settings (no grid point), all rows of older runs."""
    if table.empty or "point" not in table:
        return table
    return table[table["point"].fillna("") == ""]


def loop_tier(tier: str) -> str:
    """The tier of the closed loop a tier's times come from (solver-internal: python-api)."""
    return Tier.PYTHON_API if tier == Tier.SOLVER_INTERNAL else tier


@dataclass(frozen=True)
class Accuracy:
    """What a ranking demands of an answer: ‖x − x*‖∞ ≤ ``tol`` on at least ``share`` of a
    scenario's QPs, and a closed loop with every step solved."""

    tol: float
    share: float

    def words(self, scenarios: int) -> str:
        """ "‖x − x*‖∞ ≤ 1e-06 on ≥ 99 % of the QPs of each of the 7 scenarios"."""
        share = "every QP" if self.share >= 1 else f"≥ {self.share:.0%} of the QPs"
        where = "of the scenario" if scenarios == 1 else f"of each of the {scenarios} scenarios"
        return f"‖x − x*‖∞ ≤ {self.tol:.0e} on {share} {where}"


def _checks(tracking: pd.DataFrame, xval: pd.DataFrame, tier: str, acc: Accuracy) -> dict:
    """(scenario, solver) → "" when the scenario counts, else why it does not."""
    loops = tracking[tracking["tier"] == loop_tier(tier)] if not tracking.empty else tracking
    status = {(r.scenario, r.solver): r for r in loops.itertuples()}
    success = {(r.scenario, r.solver): r.success_rate for r in xval.itertuples()}
    out = {}
    for key in set(status) | set(success):
        loop = status.get(key)
        rate = success.get(key, math.nan)
        if loop is not None and loop.status != "ok":
            failed = getattr(loop, "failed_steps", math.nan)
            out[key] = f"closed loop {loop.status}" + (
                f" ({int(failed)} steps unsolved)" if np.isfinite(failed) and failed > 0 else ""
            )
        elif not np.isfinite(rate):
            out[key] = "no cross-validation"
        elif rate < acc.share:
            out[key] = f"{rate:.0%} of answers within {acc.tol:.0e}"
        else:
            out[key] = ""
    return out


def ranking(
    timing: pd.DataFrame,
    tracking: pd.DataFrame,
    xval: pd.DataFrame,
    tier: str,
    acc: Accuracy,
) -> pd.DataFrame:
    """One tier's ranking at accuracy ``acc``: one row per solver with its µs per step on
    each scenario (``us``), what each scenario counts (``reasons``, "" where it counts), the
    charged shifted geometric mean ``sgm_us``, ``ranked`` (every scenario counts), ``x_best``
    (relative to the fastest ranked solver) and ``reason`` for those not ranked. Ranked
    solvers first, by ``sgm_us``; then the others, fewest failing scenarios first."""
    t = timing[timing["tier"] == tier] if not timing.empty else timing
    if t.empty:
        return pd.DataFrame()
    checks = _checks(tracking, xval, tier, acc)
    rows = []
    for solver, sub in t.groupby("solver", sort=False):
        us = dict(zip(sub["scenario"], sub["us_per_step"], strict=True))
        reasons = {sc: checks.get((sc, solver), "no cross-validation") for sc in us}
        reasons = {sc: r or ("" if np.isfinite(us[sc]) else "no time") for sc, r in reasons.items()}
        charged = [us[sc] if not reasons[sc] else FAIL_US for sc in us]
        failing = [sc for sc in us if reasons[sc]]
        rows.append(
            {
                "solver": solver,
                "us": us,
                "reasons": reasons,
                "sgm_us": shifted_geometric_mean(np.array(charged) * 1e-6, SHIFT_US * 1e-6) * 1e6,
                "ranked": not failing,
                "failing": len(failing),
                "reason": _reason(reasons, failing),
            }
        )
    out = pd.DataFrame(rows).sort_values(
        ["ranked", "failing", "sgm_us"], ascending=[False, True, True]
    )
    best = out.loc[out["ranked"], "sgm_us"].min() if out["ranked"].any() else np.nan
    out["x_best"] = out["sgm_us"] / best
    return out.reset_index(drop=True)


def _reason(reasons: dict[str, str], failing: list[str]) -> str:
    """ "2 of 7 scenarios miss it; five_star: 76% of answers within 1e-06" ("" if none)."""
    if not failing:
        return ""
    return (
        f"{len(failing)} of {len(reasons)} scenarios miss it; {failing[0]}: {reasons[failing[0]]}"
    )


def family_note(family: str | None) -> str:
    """A label for families a reader must not take for off-the-shelf solvers."""
    if family == Family.STRUCTURED:
        return " (structured: uses diagonal H, bounds and the m equality rows)"
    return ""


def verdict_lines(
    rankings: dict[str, pd.DataFrame],
    acc: Accuracy,
    scenarios: int,
    families: dict[str, str] | None = None,
) -> list[str]:
    """One sentence per tier: the accuracy it holds at, the fastest ranked solver with its
    time, the next ones with their ratios, and the solvers not ranked with the first
    reason."""
    families = families or {}
    lines = []
    for tier in TIERS:
        r = rankings.get(tier)
        if r is None or r.empty:
            continue
        head = f"**{tier}** ({_TIER_WORDS[tier]}): at {acc.words(scenarios)}, with every "
        head += "closed-loop step solved, "
        ranked, rest = r[r["ranked"]], r[~r["ranked"]]
        if ranked.empty:
            line = head + "no solver of this tier meets that accuracy on every scenario"
        else:
            best = ranked.iloc[0]
            line = (
                head + f"the fastest is `{best.solver}`{family_note(families.get(best.solver))} at "
                f"{best.sgm_us:.3g} µs per step"
            )
            nxt = [f"`{x.solver}` (×{_ratio(x.x_best)})" for x in ranked.iloc[1:3].itertuples()]
            if nxt:
                line += ", then " + ", ".join(nxt)
            line += _floor_words(ranked, families)
        if not rest.empty:
            shown = ", ".join(f"`{x.solver}` ({x.reason})" for x in rest.iloc[:3].itertuples())
            more = f", and {len(rest) - 3} more (see the rankings)" if len(rest) > 3 else ""
            line += f". Not ranked: {shown}{more}"
        lines.append(line + ".")
    return lines


def structured_floor(ranked: pd.DataFrame, families: dict[str, str]) -> float:
    """The shifted geometric mean [µs per step] of the fastest ranked structured method of
    a tier (the floor the others are read against), NaN if none is ranked."""
    floor = ranked[[families.get(s) == Family.STRUCTURED for s in ranked["solver"]]]
    return float(floor["sgm_us"].min()) if not floor.empty else math.nan


def _floor_words(ranked: pd.DataFrame, families: dict[str, str]) -> str:
    """How the fastest general solver reads against the structured floor ("" without one)."""
    floor = structured_floor(ranked, families)
    general = ranked[[families.get(s) != Family.STRUCTURED for s in ranked["solver"]]]
    if not math.isfinite(floor) or general.empty:
        return ""
    best = general.iloc[0]
    if ranked.iloc[0].solver == best.solver:
        return f"; the structured method takes ×{_ratio(floor / best.sgm_us)} its time"
    return (
        f"; the fastest general solver is `{best.solver}` at {best.sgm_us:.3g} µs per step, "
        f"×{_ratio(best.sgm_us / floor)} the structured floor"
    )


def _ratio(x: float) -> str:
    """1.37 → "1.4", 13.7 → "14", 248 → "248"."""
    return f"{x:.2g}" if x < 100 else f"{x:.0f}"


def front_points(
    timing: pd.DataFrame, tracking: pd.DataFrame, xval: pd.DataFrame, scenarios: list[str]
) -> pd.DataFrame:
    """Every (tier, solver, point) measured on all of ``scenarios``: ``us`` (shifted
    geometric mean of µs per step over them), ``err_worst`` and ``err_p99`` (the largest
    over them of the stream's worst and p99 ‖x − x*‖∞), ``success`` (the least share
    within success_tol) and ``clean`` (every closed-loop step solved)."""
    if timing.empty or xval.empty:
        return pd.DataFrame()
    t = timing[timing["scenario"].isin(scenarios)].copy()
    x = xval[xval["scenario"].isin(scenarios)].copy()
    for df in (t, x, tracking):
        if "point" not in df:
            df["point"] = ""
        df["point"] = df["point"].fillna("")
    if "x_error_p99" in x:  # a stream whose p99 is inf (answers dropped as failed) is not
        # exact because the few answers kept were: its worst is at least its p99
        x["x_error_worst"] = np.maximum(x["x_error_worst"], x["x_error_p99"])
    loops = tracking[tracking["scenario"].isin(scenarios)] if not tracking.empty else tracking
    clean = {(r.scenario, r.solver, r.tier, r.point): r.status == "ok" for r in loops.itertuples()}
    acc = x.groupby(["solver", "point"]).agg(
        err_worst=("x_error_worst", "max"),
        err_p99=("x_error_p99", "max") if "x_error_p99" in x else ("x_error_worst", "max"),
        success=("success_rate", "min"),
        n_acc=("scenario", "nunique"),
    )
    rows = []
    for (tier, solver, point), sub in t.groupby(["tier", "solver", "point"]):
        if sub["scenario"].nunique() < len(scenarios) or (solver, point) not in acc.index:
            continue
        a = acc.loc[(solver, point)]
        if a.n_acc < len(scenarios):
            continue
        ok = all(clean.get((sc, solver, loop_tier(tier), point), True) for sc in sub.scenario)
        us = shifted_geometric_mean(sub["us_per_step"].to_numpy() * 1e-6, SHIFT_US * 1e-6) * 1e6
        rows.append({"tier": tier, "solver": solver, "point": point, "us": us,
                     "err_worst": a.err_worst, "err_p99": a.err_p99, "success": a.success,
                     "clean": ok})  # fmt: skip
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["on_front"] = False
    for _, sub in out.groupby("tier"):
        out.loc[sub.index, "on_front"] = pareto(sub["us"].to_numpy(), sub["err_worst"].to_numpy(),
                                                sub["clean"].to_numpy())  # fmt: skip
    return out.sort_values(["tier", "us"]).reset_index(drop=True)


def pareto(us: np.ndarray, err: np.ndarray, usable: np.ndarray | None = None) -> np.ndarray:
    """Which points are on the time–accuracy front: usable (a clean loop and a finite
    error) and not dominated, i.e. no other usable point has ``us`` ≤ and ``err`` ≤ with one
    strictly smaller. Errors below :data:`EXACT` are taken as EXACT."""
    us = np.asarray(us, dtype=float)
    err = np.maximum(np.asarray(err, dtype=float), EXACT)
    ok = np.isfinite(us) & np.isfinite(err)
    if usable is not None:
        ok &= np.asarray(usable, dtype=bool)
    on = np.zeros(us.shape, dtype=bool)
    for i in np.flatnonzero(ok):
        others = ok.copy()
        others[i] = False
        le = (us <= us[i]) & (err <= err[i]) & others
        strict = (us < us[i]) | (err < err[i])
        on[i] = not np.any(le & strict)
    return on
