"""``rmpbench compare A B``: run B against run A, per scenario, solver and timing tier.

For every (scenario, solver, tier, grid point) in either run (the point: "" for a run's own
settings, "preset=paper" or "tol=1e-06" for the paper's comparison and the front; a table
of an older rmpbench without points is read as the run's own): the time ratio B/A of the median
trajectory time (only between rows of the same tier measured on the same CPU model, the
"host class"; otherwise no ratio is given), drift ‖θ(T) − θ(0)‖, max position error, the
cross-validation's success rate, worst error ‖x − x*‖∞ and status, and the closed loop's
status. These are regressions, each flagged in the table (the flag ends in "!"):

- time, drift, error, x_error_worst: B worse than A by more than the relative threshold
  (default 10 %; the "error" threshold serves both errors; changes below an absolute 1e-12
  are ignored); an error that became infinite (an answer without x) is worse;
- success: B's success rate below A's by more than the threshold (default 0.01), or NaN in
  B where A had one (B's cross-validation ended in an error or is missing);
- status, xval status: "ok" in A, anything else in B;
- missing in B: a (scenario, solver, tier, point) of A that B does not have: a solver, a
  scenario or a case B lost, at any point; the rows of another point never stand in for it
  (a row only in B is flagged, not a regression).

``--fail-on-regression`` makes the command exit 1 on any of them (for CI). The table is
printed and written as Markdown.

Runs are read by the one run loader (:mod:`rmpbench.results`): their case records, else
their results/cases table (a committed run), into the same tables a report writes. A run of
an older rmpbench without timing tiers is read as compiled for the PLPE methods and
python-api for the others (what it measured).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rmpbench.errors import ConfigError
from rmpbench.plpe.methods import METHODS
from rmpbench.results import case_rows, tables_of, with_metadata
from rmpbench.words import CaseStatus, Tier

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
            raise ConfigError(f"threshold: {value!r} is not a number") from None
        if not number >= 0:
            raise ConfigError(f"threshold: must be ≥ 0, got {value!r}")
        if not sep:
            out = dict.fromkeys(METRICS, number)
        elif name in METRICS:
            out[name] = number
        else:
            raise ConfigError(f"threshold: unknown metric {name!r}; valid: {', '.join(METRICS)}")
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
    out["tier"] = np.where(out["solver"].isin(METHODS), Tier.COMPILED, Tier.PYTHON_API)
    notes.append(
        f"{what} has no timing tiers (an older rmpbench): read as compiled for the PLPE "
        "methods, python-api for the others"
    )
    return out


def _with_point(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with a ``point`` column of text ("" for the run's own settings)."""
    if df.empty:
        return df
    out = df.copy()
    out["point"] = out["point"].fillna("").astype(str) if "point" in out else ""
    return out


def _with_cpu(df: pd.DataFrame, cpu: str | None) -> pd.DataFrame:
    if df.empty:
        return df
    out = df.copy()
    if "cpu" not in out.columns or out["cpu"].isna().all():
        out["cpu"] = cpu
    return out


def load_run(path: str | Path) -> Run:
    """The timing, tracking and cross-validation tables of a run folder, made by
    :func:`rmpbench.results.tables_of` from its cases (the one run loader's).

    Raises:
        ConfigError: (a ValueError) the folder holds neither a readable case record nor a
            cases table: not a run folder.
    """
    path = Path(path)
    cases = case_rows(path)
    notes: list[str] = []
    tables = tables_of(_with_tier(cases, notes, str(path)))
    timing, tracking, xval = (
        _with_point(with_metadata(tables[name], cases)) for name in ("timing", "tracking", "xval")
    )
    cpu = _json(path / "environment.json").get("cpu")
    settings = _json(path / "settings.json") or None
    return Run(path, _with_cpu(timing, cpu), tracking, xval, notes, settings)


def _json(path: Path) -> dict:
    """The JSON object of ``path``; {} when it is missing or unreadable."""
    try:
        found = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return found if isinstance(found, dict) else {}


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


_KEYS = ["scenario", "solver", "tier", "point"]
#: What identifies a cross-validation (the same in every tier of a solver).
_XVAL_KEYS = ["scenario", "solver", "point"]
#: The tier of a solver that ran on the stream only (no closed loop, e.g. cvxpy).
STREAM_ONLY = "(stream only)"
_QUALITY = ["drift_norm", "max_position_error", "status"]
_XVAL = ["success_rate", "x_error_worst", "xval_status"]


def _quality(run: Run) -> pd.DataFrame:
    """Per (scenario, solver, tier, point): the closed loop's drift, max error and status, and the
    solver's cross-validation success rate, worst error and status (the same in every tier
    of a solver; a solver on the stream only has tier STREAM_ONLY)."""
    tr = run.tracking
    t = run.timing
    if not tr.empty and not t.empty and "tier" in tr and (t["tier"] == Tier.SOLVER_INTERNAL).any():
        # the solver-internal tier is the solver's clock in the python-api loop: same loop
        clocked = t.loc[t["tier"] == Tier.SOLVER_INTERNAL, _XVAL_KEYS].drop_duplicates()
        inner = tr[tr["tier"] == Tier.PYTHON_API].merge(clocked, on=_XVAL_KEYS)
        tr = pd.concat([tr, inner.assign(tier=str(Tier.SOLVER_INTERNAL))], ignore_index=True)
    if tr.empty:
        q = pd.DataFrame(columns=[*_KEYS, *_QUALITY])
    else:
        q = tr.drop_duplicates(_KEYS).reindex(columns=[*_KEYS, *_QUALITY])
    if not run.xval.empty:
        xv = run.xval.drop_duplicates(_XVAL_KEYS).rename(columns={"status": "xval_status"})
        xv = xv.reindex(columns=[*_XVAL_KEYS, *_XVAL])
        q = q.merge(xv, on=_XVAL_KEYS, how="outer")
    else:
        q = q.assign(**dict.fromkeys(_XVAL, np.nan))
    q["tier"] = q["tier"].fillna(STREAM_ONLY)
    return q


def _times(run: Run) -> pd.DataFrame:
    t = run.timing
    if t.empty:
        return pd.DataFrame(columns=[*_KEYS, "cpu", "median_s"])
    return t.drop_duplicates([*_KEYS, "cpu"])[[*_KEYS, "cpu", "median_s"]]


def _worse(a: float, b: float, threshold: float) -> bool:
    """B's ``b`` worse (larger) than A's ``a`` past the relative ``threshold`` (and by more
    than 1e-12); a value that became infinite is worse, a missing one is not judged here."""
    if np.isnan(a) or np.isnan(b) or np.isinf(a):
        return False
    if np.isinf(b):
        return True
    return b - a > _ABS_FLOOR and b > a * (1.0 + threshold)


def _number(r: pd.Series | None, col: str) -> float:
    if r is None or col not in r or pd.isna(r[col]):
        return np.nan
    return float(r[col])


def _text(r: pd.Series | None, col: str) -> str | None:
    if r is None or col not in r or not isinstance(r[col], str):
        return None
    return r[col]


def _time_flags(row: dict, ts: pd.DataFrame, tt: pd.DataFrame, th: float) -> list[str]:
    """The time columns of ``row`` and the time flags (a slowdown is a regression)."""
    time_a = float(tt.median_s_a.iloc[0]) if len(tt) else np.nan
    time_b = float(tt.median_s_b.iloc[0]) if len(tt) else np.nan
    row["time_a_s"], row["time_b_s"] = time_a, time_b
    row["time_ratio"] = np.nan
    if len(ts):
        ratio = float(ts.median_s_b.iloc[0] / ts.median_s_a.iloc[0])
        row["time_ratio"] = ratio
        if ratio > 1.0 + th:
            return [f"slower ×{ratio:.2f}!"]
        if ratio < 1.0 / (1.0 + th):
            return [f"faster ×{ratio:.2f}"]
        return []
    if np.isfinite(time_a) and np.isfinite(time_b):
        cpus = (tt.cpu_a.iloc[0], tt.cpu_b.iloc[0])
        return [f"no time ratio: other CPU ({cpus[0]} / {cpus[1]})"]
    return []


def _quality_flags(row: dict, r: pd.Series | None, th: dict[str, float]) -> list[str]:
    """The closed loop's and the cross-validation's columns of ``row`` and their flags; a
    flag that ends in "!" is a regression."""
    flags: list[str] = []
    for col, name in (
        ("drift_norm", "drift"),
        ("max_position_error", "error"),
        ("x_error_worst", "x_error_worst"),
    ):
        va, vb = _number(r, f"{col}_a"), _number(r, f"{col}_b")
        row[f"{name}_a"], row[f"{name}_b"] = va, vb
        if _worse(va, vb, th["error" if name == "x_error_worst" else name]):
            flags.append(f"{name} ×{vb / va:.2f}!" if va > 0 else f"{name} up!")
    sa, sb = _number(r, "success_rate_a"), _number(r, "success_rate_b")
    row["success_a"], row["success_b"] = sa, sb
    if np.isfinite(sa) and np.isnan(sb):
        flags.append(f"success {sa:.3g}→NaN!")
    elif np.isfinite(sa) and np.isfinite(sb) and sa - sb > th["success"]:
        flags.append(f"success {sa:.3g}→{sb:.3g}!")
    for col, what in (("status", "status"), ("xval_status", "xval status")):
        st_a, st_b = _text(r, f"{col}_a"), _text(r, f"{col}_b")
        row[f"{col}_a"], row[f"{col}_b"] = st_a, st_b
        if st_a == CaseStatus.OK and st_b is not None and st_b != CaseStatus.OK:
            flags.append(f"{what} ok→{st_b}!")
    return flags


def compare_runs(a: Run, b: Run, thresholds: dict[str, float] | None = None) -> pd.DataFrame:
    """One row per (scenario, solver, tier, point) present in either run, with A's and B's
    values, the time ratio (same tier and CPU model only), the flags and whether it
    regressed.

    Regressions (their flags end in "!"): a row of A missing from B (a solver, scenario or
    case B lost), a slowdown, a rise in drift, max position error or the cross-validation's
    worst error, a drop in success rate, a success that became NaN, a status "ok" that
    became anything else."""
    th = dict(DEFAULT_THRESHOLDS, **(thresholds or {}))
    q = _quality(a).merge(_quality(b), on=_KEYS, how="outer", suffixes=("_a", "_b"))
    ta, tb = _times(a), _times(b)
    same = ta.merge(tb, on=[*_KEYS, "cpu"], suffixes=("_a", "_b")).drop_duplicates(_KEYS)
    anyt = ta.drop_duplicates(_KEYS).merge(
        tb.drop_duplicates(_KEYS), on=_KEYS, how="outer", suffixes=("_a", "_b")
    )
    in_a = _key_set(_quality(a), ta)
    in_b = _key_set(_quality(b), tb)
    rows = []
    for k in pd.concat([q[_KEYS], anyt[_KEYS]]).drop_duplicates().itertuples(index=False):
        key = (k.scenario, k.solver, k.tier, k.point)
        r = _row_of(q, key)
        row: dict[str, Any] = dict(zip(_KEYS, key, strict=True))
        flags = _time_flags(row, _row_of_frame(same, key), _row_of_frame(anyt, key), th["time"])
        flags += _quality_flags(row, r, th)
        if key not in in_b:
            flags.append("missing in B!")
        elif key not in in_a:
            flags.append("only in B")
        row["flags"] = "; ".join(flags)
        row["regression"] = any(f.endswith("!") for f in flags)
        rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        out = out.sort_values(["scenario", "tier", "solver", "point"]).reset_index(drop=True)
    return out


def _key_set(quality: pd.DataFrame, times: pd.DataFrame) -> set[tuple]:
    keys = pd.concat([quality[_KEYS], times[_KEYS]]) if not times.empty else quality[_KEYS]
    return set(keys.itertuples(index=False, name=None))


def _row_of_frame(df: pd.DataFrame, key: tuple) -> pd.DataFrame:
    scenario, solver, tier, point = key
    sel = (df.scenario == scenario) & (df.solver == solver) & (df.tier == tier)
    return df[sel & (df.point == point)]


def _row_of(q: pd.DataFrame, key: tuple) -> pd.Series | None:
    sel = _row_of_frame(q, key)
    return sel.iloc[0] if len(sel) else None


def missing_in_b(table: pd.DataFrame) -> list[str]:
    """Lines naming the solvers and scenarios of A that B lacks entirely."""
    if table.empty:
        return []
    gone = table[table["flags"].str.contains("missing in B!", regex=False)]
    lines = []
    for col, what in (("solver", "solver"), ("scenario", "scenario")):
        present = set(table.loc[~table.index.isin(gone.index), col])
        lost = sorted(set(gone[col]) - present)
        if lost:
            lines.append(f"B lacks every row of {what}(s) {', '.join(lost)} (regressions)")
    return lines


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
        *(f"- **{line}**" for line in missing_in_b(table)),
        "",
        f'**{len(reg)} regression(s)** in {len(table)} rows (their flags end in "!").\n',
    ]
    if not reg.empty:
        lines += ["## Regressions\n", _md(reg), ""]
    lines += ["## All rows\n", _md(table)]
    return "\n".join(lines) + "\n"


def _md(df: pd.DataFrame) -> str:
    if df.empty:
        return "_(nothing to compare)_\n"
    return df.to_markdown(index=False, floatfmt=".3g") + "\n"
