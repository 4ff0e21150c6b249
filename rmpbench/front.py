"""The time–accuracy front, as data: each solver at several accuracies (its points: tol for
the PLPE methods, the presets for the others), x = µs per step (shifted geometric mean over
the front's scenarios), y = the worst (and the p99) of ‖x − x*‖∞ over their streams, every
answer with an x measured whatever its status. A point is on the front when it is usable
(a clean closed loop, an answer to every QP) and no other usable point is at least as fast
and at least as accurate; errors below :data:`EXACT` count as exact (their differences are
rounding). :mod:`rmpbench.report.front` draws it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.metrics import shifted_geometric_mean
from rmpbench.words import CaseStatus, Tier

#: ‖x − x*‖∞ below which two answers are equally exact (rounding) on the front.
EXACT = 1e-14


def _loop_tier(tier: str) -> str:
    return Tier.PYTHON_API if tier == Tier.SOLVER_INTERNAL else tier


def _with_point(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    df["point"] = df["point"].fillna("") if "point" in df else ""
    return df


def _accuracy(x: pd.DataFrame) -> pd.DataFrame:
    """Per (solver, point): the largest worst and p99 error over the scenarios, the least
    success share, the answers missing, and on how many scenarios it was measured."""
    if "x_error_p99" in x:  # a stream's worst is at least its p99
        x["x_error_worst"] = np.maximum(x["x_error_worst"], x["x_error_p99"])
    if "answers_missing" not in x:
        x["answers_missing"] = 0
    return x.groupby(["solver", "point"]).agg(
        err_worst=("x_error_worst", "max"),
        err_p99=("x_error_p99", "max") if "x_error_p99" in x else ("x_error_worst", "max"),
        success=("success_rate", "min"),
        missing=("answers_missing", "sum"),
        n_acc=("scenario", "nunique"),
    )


def _clean(loop) -> bool:
    """A closed loop with no failed step: every step solved, or applied although the check
    found it inaccurate (a loose point's loop is usable; its error says how good)."""
    if loop.status == CaseStatus.OK:
        return True
    inaccurate = getattr(loop, "inaccurate_steps", 0)
    inaccurate = 0 if inaccurate is None or not np.isfinite(inaccurate) else inaccurate
    return loop.status == CaseStatus.FAILED and loop.failed_steps <= inaccurate


def front_candidates(
    timing: pd.DataFrame, tracking: pd.DataFrame, xval: pd.DataFrame, scenarios: list[str]
) -> pd.DataFrame:
    """The front's candidates, one row per (tier, solver, point) measured on all of
    ``scenarios`` (rows of one host): ``us`` (shifted geometric mean of µs per step over
    them), ``err_worst`` and ``err_p99`` (the largest over them of the stream's worst and
    p99 ‖x − x*‖∞), ``success`` (the least share within success_tol), ``missing`` (QPs
    answered with no x), ``clean`` (no closed-loop step failed: see :func:`_clean`) and
    ``on_front`` (the front itself)."""
    if timing.empty or xval.empty or "x_error_worst" not in xval:
        return pd.DataFrame()
    t = _with_point(timing[timing["scenario"].isin(scenarios)])
    acc = _accuracy(_with_point(xval[xval["scenario"].isin(scenarios)]))
    loops = (
        _with_point(tracking[tracking["scenario"].isin(scenarios)])
        if not tracking.empty
        else tracking
    )
    clean = {(r.scenario, r.solver, r.tier, r.point): _clean(r) for r in loops.itertuples()}
    rows = []
    for (tier, solver, point), sub in t.groupby(["tier", "solver", "point"]):
        if sub["scenario"].nunique() < len(scenarios) or (solver, point) not in acc.index:
            continue
        a = acc.loc[(solver, point)]
        if a.n_acc < len(scenarios):
            continue
        ok = all(clean.get((sc, solver, _loop_tier(tier), point), True) for sc in sub.scenario)
        us = shifted_geometric_mean(sub["us_per_step"].to_numpy() * 1e-6) * 1e6
        rows.append(
            {
                "tier": tier,
                "solver": solver,
                "point": point,
                "us": us,
                "err_worst": a.err_worst,
                "err_p99": a.err_p99,
                "success": a.success,
                "missing": int(a.missing),
                "clean": ok,
            }
        )
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    out["on_front"] = False
    for _, sub in out.groupby("tier"):
        usable = sub["clean"].to_numpy() & (sub["missing"].to_numpy() == 0)
        out.loc[sub.index, "on_front"] = pareto(
            sub["us"].to_numpy(), sub["err_worst"].to_numpy(), usable
        )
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
