"""Tidy tables (pandas) built from a run's stored case rows.

Every table keeps the case's grid ``point`` ("" for the run's own settings: the paper's
comparison and the time–accuracy front are points, see :mod:`rmpbench.run_config`). Read a run
folder's tables with :func:`rmpbench.results.load`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.plpe.methods import METHODS
from rmpbench.words import CaseStatus, Clock, Kind, Tier


def _order(solvers) -> list[str]:
    solvers = list(dict.fromkeys(solvers))
    return [s for s in METHODS if s in solvers] + sorted(s for s in solvers if s not in METHODS)


def cases_frame(rows: list[dict]) -> pd.DataFrame:
    """One row per case (all kinds), as stored."""
    return pd.DataFrame(rows)


#: The columns that name a case's row and its status: the first of the tracking and
#: cross-validation tables.
_CASE_COLUMNS = ("scenario", "solver", "tier", "point", "status")


def _kind(df: pd.DataFrame, kind: str) -> pd.DataFrame:
    if df.empty or "kind" not in df:
        return pd.DataFrame()
    out = df[df["kind"] == kind].copy()
    out["point"] = out["point"].fillna("") if "point" in out else ""
    return out


def solver_internal_rows(loops: pd.DataFrame) -> pd.DataFrame:
    """The solver-internal tier, derived from the python-api closed loops: the same rows with
    the solver's own clock (``internal_*``) as their times, where the solver keeps one."""
    if loops.empty or "internal_total" not in loops:
        return loops.iloc[0:0]
    rows = loops[(loops["tier"] == Tier.PYTHON_API) & loops["internal_total"].notna()].copy()
    rows["total_time"] = rows["internal_total"]
    for q in ("p50", "p99", "max"):
        if f"internal_{q}" in rows:
            rows[f"latency_{q}"] = rows[f"internal_{q}"]
    rows["tier"] = str(Tier.SOLVER_INTERNAL)
    # whose clock (rmpbench.words.Clock); a record without one predates the label: its
    # time may be a wrapper's, so it is labelled so
    rows["clock"] = rows["clock"].fillna(Clock.WRAPPER) if "clock" in rows else str(Clock.WRAPPER)
    return rows


def timing_table(df: pd.DataFrame) -> pd.DataFrame:
    """Compute time per trajectory over the repeats: median, min, max [s] (Tables II, V),
    one row per scenario, solver, timing tier and grid point, with µs per step.

    Tiers: "compiled" (the whole loop compiled, no Python per step), "python-api" (one
    solve_qp call per step from Python; the loop's wall time), and "solver-internal" (the
    sum of the solver's per-step solve times in the python-api runs, where it has them;
    ``clock`` says whose: "solver", the solver's own timer, or "wrapper", a timer around
    its call where it reports none). Times are comparable only within a tier. ``sampled``:
    the loop ran its first ``steps`` of ``steps_total`` only (its projected time exceeded
    the run's budget).
    """
    tr = _kind(df, Kind.TRACK)
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["status"] != CaseStatus.ERROR].copy()
    if "timed" in tr:
        tr = tr[tr["timed"].fillna(True).astype(bool)]
    if tr.empty:
        return pd.DataFrame()
    loops = tr.drop(columns=["clock"], errors="ignore")  # a clock labels solver-internal rows
    both = pd.concat([loops, solver_internal_rows(tr)], ignore_index=True)
    if "clock" not in both:
        both["clock"] = None
    both["per_step"] = both["total_time"] / both["steps"]
    for col in ("steps_total", "sampled"):
        if col not in both:
            both[col] = both["steps"] if col == "steps_total" else False
    # times measured on different hosts are never pooled (nor ranked together)
    by = ["scenario", "solver", "tier", "point", *(["host"] if "host" in both else [])]
    g = both.groupby(by, dropna=False)
    out = pd.DataFrame(
        {
            "repeats": g.size(),
            "median_s": g["total_time"].median(),
            "min_s": g["total_time"].min(),
            "max_s": g["total_time"].max(),
            "us_per_step": 1e6 * g["per_step"].median(),
            "steps": g["steps"].first(),
            "steps_total": g["steps_total"].first(),
            "sampled": g["sampled"].agg(lambda v: bool(np.any(v.fillna(False).astype(bool)))),
            "clock": g["clock"].agg(_one_clock),
        }
    ).reset_index()
    return _sorted(_host_last(out))


def _one_clock(clocks: pd.Series) -> str | None:
    """The clock of a solver-internal row over its repeats ("wrapper" when any repeat's
    was), None on the rows of the other tiers."""
    seen = set(clocks.dropna())
    if not seen:
        return None
    return str(Clock.SOLVER) if seen == {Clock.SOLVER} else str(Clock.WRAPPER)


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


_TIER_ORDER = {Tier.COMPILED: 0, Tier.SOLVER_INTERNAL: 1, Tier.PYTHON_API: 2}


def _sorted(out: pd.DataFrame) -> pd.DataFrame:
    order = {s: i for i, s in enumerate(_order(out["solver"]))}

    def key(col):
        if col.name == "solver":
            return col.map(order)
        if col.name == "tier":
            return col.map(_TIER_ORDER)
        return col

    by = [c for c in ("scenario", "tier", "solver", "point") if c in out.columns]
    return out.sort_values(by, key=key).reset_index(drop=True)


def tracking_table(df: pd.DataFrame) -> pd.DataFrame:
    """Drift norm, max error, iterations, per-step latency and limit checks (repeat 0)."""
    tr = _kind(df, Kind.TRACK)
    if tr.empty:
        return pd.DataFrame()
    tr = tr[tr["repeat"] == 0]
    cols = [
        *_CASE_COLUMNS,
        "steps",
        "sampled",
        "drift_norm",
        "max_position_error",
        "iterations_mean",
        "iterations_max",
        "latency_p50",
        "latency_p99",
        "latency_max",
        "failed_steps",
        "inaccurate_steps",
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
    tr = _kind(df, Kind.TRACK)
    if tr.empty or "internal_p50" not in tr:
        return pd.DataFrame()
    rows = solver_internal_rows(tr[tr["repeat"] == 0])
    out = rows[["scenario", "solver", "tier", "point"]].copy()
    for q in ("p50", "p99", "max"):
        out[f"us_{q}"] = 1e6 * rows[f"latency_{q}"]
    out["host"] = rows["host"] if "host" in rows else None
    return _sorted(out)


def _one_tier(tr: pd.DataFrame) -> pd.DataFrame:
    """One row per scenario and solver: the compiled run where there is one (the trajectory
    does not depend on the tier, up to the solver's accuracy)."""
    rank = tr["tier"].map({Tier.COMPILED: 0}).fillna(1)
    first = tr.assign(_rank=rank).sort_values("_rank", kind="stable")
    return first.drop_duplicates(["scenario", "solver", "point"]).drop(columns="_rank")


def drift_table(df: pd.DataFrame) -> pd.DataFrame:
    """Joint drift θ(T) − θ(0) per joint and its 2-norm [rad] (Tables III, IV), repeat 0."""
    tr = _kind(df, Kind.TRACK)
    if tr.empty:
        return pd.DataFrame()
    tr = _one_tier(tr[tr["repeat"] == 0])
    joints = sorted(
        (c for c in tr.columns if c.startswith("drift_") and c[6:].isdigit()),
        key=lambda c: int(c[6:]),
    )
    out = tr.reindex(columns=["scenario", "solver", "point", *joints, "drift_norm", "host"]).copy()
    return _sorted(out)


def xval_table(df: pd.DataFrame) -> pd.DataFrame:
    """Cross-validation on the subproblem stream, with the shifted geometric mean of solve
    time relative to the best solver of the scenario *in the same timing tier* (``tier``:
    how ``time_us_median`` was measured; ``internal_us_median`` is the solver's own clock).

    ``success_rate`` counts an answer without x as a failure; ``answers_missing`` is how
    many QPs have none; the x_error, objective_gap and violation columns are over every
    answer with an x, whatever its status (NaN when none has)."""
    xv = _kind(df, Kind.XVAL)
    if xv.empty:
        return pd.DataFrame()
    cols = [
        *_CASE_COLUMNS,
        "problems",
        "sampled",
        "success_rate",
        "success_tol",
        "answers_missing",
        "x_error_median",
        "x_error_p99",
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
    by = ["scenario", "tier", "point", "host"]
    best = out.groupby(by, dropna=False)["time_sgm"].transform("min")
    out["sgm_ratio"] = out["time_sgm"] / best
    out["time_us_median"] = 1e6 * out.pop("time_median")
    out["internal_us_median"] = 1e6 * out.pop("internal_median")
    return _sorted(_host_last(out))


def stream_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario: how many subproblems, on what share a bound is active at x*, and the
    QP class of its task ("equality" or "cost", rmpbench.task; NaN in runs before it)."""
    st = _kind(df, Kind.STREAM)
    if st.empty:
        return pd.DataFrame()
    columns = ["scenario", "status", "problems", "active_fraction", "message", "host", "form"]
    return st.reindex(columns=columns).reset_index(drop=True)


def paper_comparison(df: pd.DataFrame, point: str = "") -> dict[str, pd.DataFrame]:
    """The paper's Tables II-V beside this run's compiled tier at grid point ``point`` (the
    run's cases at preset "paper"), per paper scenario, with time rankings."""
    from rmpbench.paper import PAPER

    timing = timing_table(df)
    if not timing.empty:
        timing = timing[(timing.tier == Tier.COMPILED) & (timing.point == point)]
    timing = one_host(timing)  # rank times of one host only
    drift = tracking_table(df)
    if not drift.empty:
        drift = drift[(drift.tier == Tier.COMPILED) & (drift.point == point)]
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
