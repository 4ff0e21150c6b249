"""``rmpbench compare A B``: run B against run A, per scenario, solver and timing tier.

For every (scenario, solver, tier) in both runs: the time ratio B/A of the median trajectory
time (only between rows of the same tier measured on the same CPU model, the "host class";
otherwise no ratio is given), drift ‖θ(T) − θ(0)‖, max position error, cross-validation
success rate and the closed loop's status. A change is flagged when it passes its threshold:

- time, drift, error: B worse than A by more than the relative threshold (default 10 %;
  drift and error changes below an absolute 1e-12 are ignored);
- success: B's success rate below A's by more than the threshold (default 0.01);
- status: "ok" in A, anything else in B.

A flagged worsening is a regression; ``--fail-on-regression`` then makes the command exit 1
(for CI). The table is printed and written as Markdown.

Runs are read from their results tables (Parquet, else CSV), so a committed run without its
case records can be compared. A run of an older rmpbench without timing tiers is read as
compiled for the PLPE methods and python-api for the others (what it measured).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rmpbench.plpe.methods import METHODS
from rmpbench.results import read_table

METRICS = ("time", "drift", "error", "success")
DEFAULT_THRESHOLDS = {"time": 0.10, "drift": 0.10, "error": 0.10, "success": 0.01}
_ABS_FLOOR = 1e-12


def parse_thresholds(items: list[str] | None) -> dict[str, float]:
    """``["0.2"]`` sets every threshold; ``["time=0.2", "success=0.05"]`` one each.

    Raises:
        ValueError: an unknown metric, or a value that is not a number ≥ 0.
    """
    out = dict(DEFAULT_THRESHOLDS)
    for item in items or []:
        name, sep, value = item.rpartition("=")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"threshold: {value!r} is not a number") from None
        if not number >= 0:
            raise ValueError(f"threshold: must be ≥ 0, got {value!r}")
        if not sep:
            out = dict.fromkeys(METRICS, number)
        elif name in METRICS:
            out[name] = number
        else:
            raise ValueError(f"threshold: unknown metric {name!r}; valid: {', '.join(METRICS)}")
    return out


@dataclass
class Run:
    """The tables of one run folder that compare reads."""

    path: Path
    timing: pd.DataFrame
    tracking: pd.DataFrame
    xval: pd.DataFrame
    notes: list[str] = field(default_factory=list)
    settings: dict[str, Any] | None = None


def _with_tier(df: pd.DataFrame, notes: list[str], what: str) -> pd.DataFrame:
    if df.empty or "tier" in df.columns:
        return df
    out = df.copy()
    out["tier"] = np.where(out["solver"].isin(METHODS), "compiled", "python-api")
    notes.append(
        f"{what} has no timing tiers (an older rmpbench): read as compiled for the PLPE "
        "methods, python-api for the others"
    )
    return out


def _with_cpu(df: pd.DataFrame, cpu: str | None) -> pd.DataFrame:
    if df.empty:
        return df
    out = df.copy()
    if "cpu" not in out.columns or out["cpu"].isna().all():
        out["cpu"] = cpu
    return out


def load_run(path: str | Path) -> Run:
    """The timing, tracking and cross-validation tables of a run folder.

    Raises:
        ValueError: the folder has no results tables (run `rmpbench report` on it first).
    """
    path = Path(path)
    timing = read_table(path, "timing")
    tracking = read_table(path, "tracking")
    xval = read_table(path, "xval")
    if timing.empty and tracking.empty and xval.empty:
        raise ValueError(
            f"{path}: no results tables (results/timing, tracking, xval); is it a run folder? "
            "(`rmpbench report DIR` rebuilds them from its cases)"
        )
    cpu = None
    env = path / "environment.json"
    if env.is_file():
        try:
            cpu = json.loads(env.read_text()).get("cpu")
        except (OSError, ValueError):
            cpu = None
    notes: list[str] = []
    timing = _with_cpu(_with_tier(timing, notes, str(path)), cpu)
    tracking = _with_tier(tracking, [], str(path))
    settings = None
    if (path / "settings.json").is_file():
        try:
            settings = json.loads((path / "settings.json").read_text())
        except (OSError, ValueError):
            settings = None
    return Run(path, timing, tracking, xval, notes, settings)


def settings_notes(a: Run, b: Run) -> list[str]:
    """How the two runs' settings differ (or that one has no settings fingerprint)."""
    from rmpbench.store import differences

    if a.settings is None or b.settings is None:
        which = " and ".join(str(r.path) for r in (a, b) if r.settings is None)
        return [f"{which}: no settings fingerprint (an older rmpbench): settings not compared"]
    if a.settings["fingerprint"] == b.settings["fingerprint"]:
        return [f"both runs have settings fingerprint {a.settings['fingerprint']}"]
    lines = differences(a.settings["settings"], b.settings["settings"], limit=8)
    return ["the runs' settings differ (A there, B here): " + "; ".join(lines)]


_KEYS = ["scenario", "solver", "tier"]


def _quality(run: Run) -> pd.DataFrame:
    tr = run.tracking
    t = run.timing
    if not tr.empty and not t.empty and "tier" in tr and (t["tier"] == "solver-internal").any():
        # the solver-internal tier is the solver's clock in the python-api loop: same loop
        clocked = t.loc[t["tier"] == "solver-internal", ["scenario", "solver"]].drop_duplicates()
        inner = tr[tr["tier"] == "python-api"].merge(clocked, on=["scenario", "solver"])
        tr = pd.concat([tr, inner.assign(tier="solver-internal")], ignore_index=True)
    if tr.empty:
        q = pd.DataFrame(columns=[*_KEYS, "drift_norm", "max_position_error", "status"])
    else:
        q = tr.drop_duplicates(_KEYS)[[*_KEYS, "drift_norm", "max_position_error", "status"]]
    if not run.xval.empty:
        xv = run.xval.drop_duplicates(["scenario", "solver"])[
            ["scenario", "solver", "success_rate"]
        ]
        q = q.merge(xv, on=["scenario", "solver"], how="outer")
    else:
        q["success_rate"] = np.nan
    return q


def _times(run: Run) -> pd.DataFrame:
    t = run.timing
    if t.empty:
        return pd.DataFrame(columns=[*_KEYS, "cpu", "median_s"])
    return t.drop_duplicates([*_KEYS, "cpu"])[[*_KEYS, "cpu", "median_s"]]


def _worse(a: float, b: float, threshold: float) -> bool:
    if not (np.isfinite(a) and np.isfinite(b)):
        return False
    return b - a > _ABS_FLOOR and b > a * (1.0 + threshold)


def compare_runs(a: Run, b: Run, thresholds: dict[str, float] | None = None) -> pd.DataFrame:
    """One row per (scenario, solver, tier) present in either run, with A's and B's values,
    the time ratio (same tier and CPU model only), the flags and whether it regressed."""
    th = dict(DEFAULT_THRESHOLDS, **(thresholds or {}))
    qa, qb = _quality(a), _quality(b)
    q = qa.merge(qb, on=_KEYS, how="outer", suffixes=("_a", "_b"), indicator=True)
    ta, tb = _times(a), _times(b)
    same = ta.merge(tb, on=[*_KEYS, "cpu"], suffixes=("_a", "_b"))
    same = same.drop_duplicates(_KEYS)
    anyt = ta.drop_duplicates(_KEYS).merge(
        tb.drop_duplicates(_KEYS), on=_KEYS, how="outer", suffixes=("_a", "_b")
    )
    rows = []
    keys = pd.concat([q[_KEYS], anyt[_KEYS]]).drop_duplicates()
    for _, k in keys.iterrows():
        sel = (q.scenario == k.scenario) & (q.solver == k.solver) & (q.tier == k.tier)
        r = q[sel].iloc[0] if sel.any() else None
        ts = same[(same.scenario == k.scenario) & (same.solver == k.solver) & (same.tier == k.tier)]
        tt = anyt[(anyt.scenario == k.scenario) & (anyt.solver == k.solver) & (anyt.tier == k.tier)]
        row: dict[str, Any] = {"scenario": k.scenario, "solver": k.solver, "tier": k.tier}
        time_a = float(tt.median_s_a.iloc[0]) if len(tt) else np.nan
        time_b = float(tt.median_s_b.iloc[0]) if len(tt) else np.nan
        row["time_a_s"], row["time_b_s"] = time_a, time_b
        flags: list[str] = []
        regressed = False
        if len(ts):
            ratio = float(ts.median_s_b.iloc[0] / ts.median_s_a.iloc[0])
            row["time_ratio"] = ratio
            if ratio > 1.0 + th["time"]:
                flags.append(f"slower ×{ratio:.2f}")
                regressed = True
            elif ratio < 1.0 / (1.0 + th["time"]):
                flags.append(f"faster ×{ratio:.2f}")
        else:
            row["time_ratio"] = np.nan
            if np.isfinite(time_a) and np.isfinite(time_b):
                cpus = (tt.cpu_a.iloc[0], tt.cpu_b.iloc[0])
                flags.append(f"no time ratio: other CPU ({cpus[0]} / {cpus[1]})")
        for col, name, label in (
            ("drift_norm", "drift", "drift"),
            ("max_position_error", "error", "error"),
        ):
            va = float(r[f"{col}_a"]) if r is not None and pd.notna(r[f"{col}_a"]) else np.nan
            vb = float(r[f"{col}_b"]) if r is not None and pd.notna(r[f"{col}_b"]) else np.nan
            row[f"{name}_a"], row[f"{name}_b"] = va, vb
            if _worse(va, vb, th[name]):
                flags.append(f"{label} ×{vb / va:.2f}" if va > 0 else f"{label} up")
                regressed = True
        sa = float(r.success_rate_a) if r is not None and pd.notna(r.success_rate_a) else np.nan
        sb = float(r.success_rate_b) if r is not None and pd.notna(r.success_rate_b) else np.nan
        row["success_a"], row["success_b"] = sa, sb
        if np.isfinite(sa) and np.isfinite(sb) and sa - sb > th["success"]:
            flags.append(f"success {sa:.3g}→{sb:.3g}")
            regressed = True
        st_a = r.status_a if r is not None else None
        st_b = r.status_b if r is not None else None
        row["status_a"], row["status_b"] = st_a, st_b
        if st_a == "ok" and isinstance(st_b, str) and st_b != "ok":
            flags.append(f"status ok→{st_b}")
            regressed = True
        in_a = (r is not None and r["_merge"] in ("both", "left_only")) or np.isfinite(time_a)
        in_b = (r is not None and r["_merge"] in ("both", "right_only")) or np.isfinite(time_b)
        if not in_b:
            flags.append("only in A")
        elif not in_a:
            flags.append("only in B")
        row["flags"] = "; ".join(flags)
        row["regression"] = regressed
        rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        out = out.sort_values(["scenario", "tier", "solver"]).reset_index(drop=True)
    return out


def render(table: pd.DataFrame, a: Run, b: Run, thresholds: dict[str, float]) -> str:
    """The comparison as Markdown: a header, the regressions, then every row."""
    reg = table[table.regression] if not table.empty else table
    lines = [
        "# rmpbench compare\n",
        f"- A: `{a.path}`",
        f"- B: `{b.path}`",
        "- thresholds: "
        + ", ".join(
            f"{k} {v:g}" + (" (relative)" if k != "success" else " (absolute)")
            for k, v in thresholds.items()
        ),
        "- time ratio: B/A of the median trajectory time, same tier and CPU model only",
        *(f"- note: {n}" for n in [*settings_notes(a, b), *a.notes, *b.notes]),
        "",
        f"**{len(reg)} regression(s)** in {len(table)} rows.\n",
    ]
    if not reg.empty:
        lines += ["## Regressions\n", _md(reg), ""]
    lines += ["## All rows\n", _md(table)]
    return "\n".join(lines) + "\n"


def _md(df: pd.DataFrame) -> str:
    if df.empty:
        return "_(nothing to compare)_\n"
    return df.to_markdown(index=False, floatfmt=".3g") + "\n"
