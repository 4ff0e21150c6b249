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
    """Compute time per trajectory over the repeats: median, min, max [s] (Tables II, V)."""
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["status"] != "error"]
    g = tr.groupby(["scenario", "solver"])["total_time"]
    out = pd.DataFrame(
        {"repeats": g.size(), "median_s": g.median(), "min_s": g.min(), "max_s": g.max()}
    ).reset_index()
    out["us_per_step"] = (
        1e6 * out["median_s"] / tr.groupby(["scenario", "solver"])["steps"].first().values
    )
    return _sorted(out)


def _sorted(out: pd.DataFrame) -> pd.DataFrame:
    order = {s: i for i, s in enumerate(_order(out["solver"]))}
    return out.sort_values(
        ["scenario", "solver"], key=lambda c: c.map(order) if c.name == "solver" else c
    ).reset_index(drop=True)


def tracking_table(df: pd.DataFrame) -> pd.DataFrame:
    """Drift norm, max error, iterations, per-step latency and limit checks (repeat 0)."""
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["repeat"] == 0]
    cols = [
        "scenario",
        "solver",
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
    return _sorted(out)


def drift_table(df: pd.DataFrame) -> pd.DataFrame:
    """Joint drift θ(T) − θ(0) per joint and its 2-norm [rad] (Tables III, IV), repeat 0."""
    tr = _kind(df, "track")
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["repeat"] == 0]
    joints = sorted(
        (c for c in tr.columns if c.startswith("drift_") and c[6:].isdigit()),
        key=lambda c: int(c[6:]),
    )
    out = tr.reindex(columns=["scenario", "solver", *joints, "drift_norm"]).copy()
    return _sorted(out)


def xval_table(df: pd.DataFrame) -> pd.DataFrame:
    """Cross-validation on the subproblem stream, with the shifted geometric mean of solve
    time relative to the best solver of the scenario."""
    xv = _kind(df, "xval")
    if xv.empty:
        return pd.DataFrame()
    cols = [
        "scenario",
        "solver",
        "status",
        "problems",
        "success_rate",
        "x_error_median",
        "x_error_worst",
        "objective_gap_worst",
        "violation_worst",
        "solve_time_median",
        "wall_time_median",
        "solve_time_sgm",
        "message",
    ]
    out = xv.reindex(columns=cols).copy()
    best = out.groupby("scenario")["solve_time_sgm"].transform("min")
    out["sgm_ratio"] = out["solve_time_sgm"] / best
    out["solve_us_median"] = 1e6 * out.pop("solve_time_median")
    out["wall_us_median"] = 1e6 * out.pop("wall_time_median")
    return _sorted(out)


def stream_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario: how many subproblems, and on what share a bound is active at x*."""
    st = _kind(df, "stream")
    if st.empty:
        return pd.DataFrame()
    return st.reindex(
        columns=["scenario", "status", "problems", "active_fraction", "message"]
    ).reset_index(drop=True)


def paper_comparison(df: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The paper's Tables II-V beside this run, per paper scenario, with time rankings."""
    timing = timing_table(df)
    drift = tracking_table(df)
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
                    "rmpbench time median [s]": float(ours_t.median_s.iloc[0])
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
        table["rmpbench rank"] = table["rmpbench time median [s]"].rank(method="min")
        out[scenario] = table
    return out
