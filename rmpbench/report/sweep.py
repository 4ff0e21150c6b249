"""A sweep folder's tables and figures: results/sweep.{parquet,csv}, figures/sweep_<param>.png.

:func:`write_sweep_results` rebuilds them from the stored records (after a sweep, and by
``rmpbench report`` or ``merge`` on a sweep folder).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.report.plotting import plt, save
from rmpbench.sweep import sweep_table

#: Beyond this magnitude a parameter's values are placed as categories, not on a number line.
_NUMBER_LINE = 1e12


def _positions(values: pd.Index) -> tuple[np.ndarray, list[str] | None]:
    """x positions of a parameter's values, and tick labels when they are categories
    (names, or numbers too large for matplotlib's number line)."""
    try:
        x = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return np.arange(len(values)), [str(v) for v in values]
    if np.all(np.isfinite(x)) and np.max(np.abs(x), initial=0.0) < _NUMBER_LINE:
        return x, None
    return np.arange(len(values)), [f"{v:g}" for v in x]


def _figure(ok: pd.DataFrame, param: str, grid: dict[str, list], panels, by, path: Path):
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (col, label) in zip(axes[0], panels, strict=True):
        for name, sub in ok.groupby(by):
            line = sub.groupby(param)[col].median()
            if param != "preset":
                line = line.sort_index()
            x, ticks = _positions(line.index)
            ax.plot(x, line.to_numpy(), "-o", ms=3, label=" · ".join(map(str, name)))
            if ticks is not None:
                ax.set_xticks(x, ticks)
        values = ok[col].dropna()
        if len(values) and (values > 0).all() and np.isfinite(values).all():
            ax.set_yscale("log")
        ax.set_xlabel(param)
        ax.set_ylabel(label)
    axes[0, 0].legend(fontsize=7)
    others = [p for p in grid if p != param]
    fig.suptitle(
        f"sweep over {param}" + (f" (median over {', '.join(others)})" if others else ""),
        fontsize=9,
    )
    return save(fig, path)


def plot_sweep(table: pd.DataFrame, grid: dict[str, list], folder: Path) -> list[Path]:
    """One figure per swept parameter: drift, max error and µs/step against it, one line per
    scenario and solver (and host, when there are several), median over the other parameters
    and the repeats. A figure that cannot be drawn is skipped with a warning: the tables are
    the results, the figures only show them."""
    paths: list[Path] = []
    ok = table[table["status"] != "error"] if "status" in table else table
    if ok.empty:
        return paths
    panels = [("drift_norm", "‖θ(T) − θ(0)‖ [rad]"), ("max_position_error", "max ‖ε‖ [m]")]
    if ok.get("us_per_step") is not None and ok["us_per_step"].notna().any():
        panels.append(("us_per_step", "time per step [µs]"))
    hosts = ok["host"].nunique() if "host" in ok else 1
    by = ["scenario", "solver", *(["host"] if hosts > 1 else [])]
    for param in (p for p in grid if p in ok):
        path = folder / f"sweep_{param.replace('.', '_')}.png"
        try:
            paths.append(_figure(ok, param, grid, panels, by, path))
        except (ValueError, OverflowError) as exc:
            plt.close("all")
            warnings.warn(f"sweep: figure {path.name} not drawn: {exc}", RuntimeWarning, 2)
    return paths


def write_sweep_results(out: str | Path) -> pd.DataFrame:
    """results/sweep.{parquet,csv} and figures/sweep_<param>.png from the stored cases."""
    from rmpbench.results import write_results
    from rmpbench.store import Store

    out = Path(out)
    store = Store(out)
    records = store.records()
    table = sweep_table(records)
    write_results(out, {"sweep": table, "cases": pd.DataFrame(records)})
    inputs = (store.stored_settings() or {}).get("settings", {})
    plot_sweep(table, inputs.get("grid") or {}, out / "figures")
    return table
