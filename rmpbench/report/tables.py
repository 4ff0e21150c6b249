"""Tidy tables (pandas) built from a run's stored case rows."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.plpe.methods import METHODS
from rmpbench.report.paper import PAPER


def _order(solvers) -> list[str]:
    solvers = list(dict.fromkeys(solvers))
    return [s for s in METHODS if s in solvers] + sorted(s for s in solvers if s not in METHODS)


def cases_frame(rows: list[dict]) -> pd.DataFrame:
    """One row per case (all kinds), as stored."""
    return pd.DataFrame(rows)


def _kind(df: pd.DataFrame, kind: str) -> pd.DataFrame:
    if df.empty or "kind" not in df:
        return pd.DataFrame()
    return df[df["kind"] == kind].copy()


def timing_table(df: pd.DataFrame) -> pd.DataFrame:
    """Compute time per trajectory over the repeats: median, min, max [s] (Tables II, V),
    one row per scenario, solver and timing tier.

    Tiers: "compiled" (the whole loop compiled, no Python per step), "python-api" (one
    solve_qp call per step from Python; the loop's wall time), and "solver-internal" (the
    sum of the solver's own per-step solve times in the python-api runs, where it keeps a
    clock). Times are comparable only within a tier.
    """
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["status"] != "error"].copy()
    internal = tr[(tr["tier"] == "python-api") & tr["internal_total"].notna()].copy()
    internal["total_time"] = internal["internal_total"]
    internal["tier"] = "solver-internal"
    both = pd.concat([tr, internal], ignore_index=True)
    # times measured on different hosts are never pooled (nor ranked together)
    by = ["scenario", "solver", "tier", *(["host"] if "host" in both else [])]
    g = both.groupby(by, dropna=False)
    out = pd.DataFrame(
        {
            "repeats": g.size(),
            "median_s": g["total_time"].median(),
            "min_s": g["total_time"].min(),
            "max_s": g["total_time"].max(),
            "steps": g["steps"].first(),
        }
    ).reset_index()
    out["us_per_step"] = 1e6 * out["median_s"] / out.pop("steps")
    return _sorted(_host_last(out))


def one_host(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``table`` measured on one host, the one with the most rows, when it holds
    several hosts' times (a merged run): times of two hosts are never ranked together."""
    if table.empty or "host" not in table or table["host"].nunique() < 2:
        return table
    return table[table["host"] == table["host"].value_counts().index[0]]


def _host_last(out: pd.DataFrame) -> pd.DataFrame:
    """The ``host`` column (where the row was computed) moved to the end."""
    if "host" in out.columns:
        out = out[[c for c in out.columns if c != "host"] + ["host"]]
    return out


_TIER_ORDER = {"compiled": 0, "solver-internal": 1, "python-api": 2}


def _sorted(out: pd.DataFrame) -> pd.DataFrame:
    order = {s: i for i, s in enumerate(_order(out["solver"]))}

    def key(col):
        if col.name == "solver":
            return col.map(order)
        if col.name == "tier":
            return col.map(_TIER_ORDER)
        return col

    by = [c for c in ("scenario", "tier", "solver") if c in out.columns]
    return out.sort_values(by, key=key).reset_index(drop=True)


def tracking_table(df: pd.DataFrame) -> pd.DataFrame:
    """Drift norm, max error, iterations, per-step latency and limit checks (repeat 0)."""
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["repeat"] == 0]
    cols = [
        "scenario",
        "solver",
        "tier",
        "status",
        "drift_norm",
        "max_position_error",
        "iterations_mean",
        "iterations_max",
        "latency_p50",
        "latency_p99",
        "latency_max",
        "failed_steps",
        "joint_limit_violation",
        "velocity_limit_violation",
        "message",
    ]
    out = tr.reindex(columns=cols).copy()
    for c in ("latency_p50", "latency_p99", "latency_max"):
        out[c.replace("latency", "us")] = 1e6 * out.pop(c)
    out["host"] = tr["host"] if "host" in tr else None
    return _sorted(_host_last(out))


def solver_internal_latency(df: pd.DataFrame) -> pd.DataFrame:
    """Per-step solve latency by the solver's own clock (python-api runs, repeat 0) [µs]."""
    tr = _kind(df, "track")
    if tr.empty or "internal_p50" not in tr:
        return pd.DataFrame()
    tr = tr[(tr["repeat"] == 0) & (tr["tier"] == "python-api") & tr["internal_p50"].notna()]
    out = tr[["scenario", "solver"]].copy()
    out["tier"] = "solver-internal"
    for q in ("p50", "p99", "max"):
        out[f"us_{q}"] = 1e6 * tr[f"internal_{q}"]
    out["host"] = tr["host"] if "host" in tr else None
    return _sorted(out)


def _one_tier(tr: pd.DataFrame) -> pd.DataFrame:
    """One row per scenario and solver: the compiled run where there is one (the trajectory
    does not depend on the tier, up to the solver's accuracy)."""
    rank = tr["tier"].map({"compiled": 0}).fillna(1)
    first = tr.assign(_rank=rank).sort_values("_rank")
    return first.drop_duplicates(["scenario", "solver"]).drop(columns="_rank")


def drift_table(df: pd.DataFrame) -> pd.DataFrame:
    """Joint drift θ(T) − θ(0) per joint and its 2-norm [rad] (Tables III, IV), repeat 0."""
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = _one_tier(tr[tr["repeat"] == 0])
    joints = sorted(
        (c for c in tr.columns if c.startswith("drift_") and c[6:].isdigit()),
        key=lambda c: int(c[6:]),
    )
    out = tr.reindex(columns=["scenario", "solver", *joints, "drift_norm", "host"]).copy()
    return _sorted(out)


def xval_table(df: pd.DataFrame) -> pd.DataFrame:
    """Cross-validation on the subproblem stream, with the shifted geometric mean of solve
    time relative to the best solver of the scenario *in the same timing tier* (``tier``:
    how ``time_us_median`` was measured; ``internal_us_median`` is the solver's own clock)."""
    xv = _kind(df, "xval")
    if xv.empty:
        return pd.DataFrame()
    cols = [
        "scenario",
        "solver",
        "tier",
        "status",
        "problems",
        "success_rate",
        "x_error_median",
        "x_error_worst",
        "objective_gap_worst",
        "violation_worst",
        "iterations_mean",
        "time_median",
        "internal_median",
        "time_sgm",
        "message",
        "host",
    ]
    out = xv.reindex(columns=cols).copy()
    # relative to the best of the same scenario, tier and host (times of two hosts are
    # never ranked together)
    best = out.groupby(["scenario", "tier", "host"], dropna=False)["time_sgm"].transform("min")
    out["sgm_ratio"] = out["time_sgm"] / best
    out["time_us_median"] = 1e6 * out.pop("time_median")
    out["internal_us_median"] = 1e6 * out.pop("internal_median")
    return _sorted(_host_last(out))


def stream_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario: how many subproblems, and on what share a bound is active at x*."""
    st = _kind(df, "stream")
    if st.empty:
        return pd.DataFrame()
    return st.reindex(
        columns=["scenario", "status", "problems", "active_fraction", "message", "host"]
    ).reset_index(drop=True)


def paper_comparison(df: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The paper's Tables II-V beside this run, per paper scenario, with time rankings."""
    timing = timing_table(df)
    timing = timing[timing.tier == "compiled"] if not timing.empty else timing
    timing = one_host(timing)  # rank times of one host only
    drift = tracking_table(df)
    drift = drift[drift.tier == "compiled"] if not drift.empty else drift
    out = {}
    for scenario, (times, drifts, t_no, d_no) in PAPER.items():
        rows = []
        for method in METHODS:
            ours_t = timing[(timing.scenario == scenario) & (timing.solver == method)]
            ours_d = drift[(drift.scenario == scenario) & (drift.solver == method)]
            rows.append(
                {
                    "method": method,
                    f"paper time median [s] (Table {t_no})": float(np.median(times[method])),
                    "rmpbench time median [s] (compiled)": float(ours_t.median_s.iloc[0])
                    if len(ours_t)
                    else np.nan,
                    f"paper drift norm [rad] (Table {d_no})": drifts[method][-1],
                    "rmpbench drift norm [rad]": float(ours_d.drift_norm.iloc[0])
                    if len(ours_d)
                    else np.nan,
                    "rmpbench max error [m]": float(ours_d.max_position_error.iloc[0])
                    if len(ours_d)
                    else np.nan,
                }
            )
        table = pd.DataFrame(rows)
        table["paper rank"] = table.iloc[:, 1].rank(method="min").astype(int)
        table["rmpbench rank"] = table["rmpbench time median [s] (compiled)"].rank(method="min")
        out[scenario] = table
    return out
