"""The bench's figures: closed-loop µs per step against n (scaling.png) and the compiled
tier's time–accuracy front (front.png)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from rmpbench.front import EXACT
from rmpbench.report.plotting import plt, save
from rmpbench.words import TIERS


def plot_scaling(rows: list[dict], path: Path) -> Path:
    """µs per closed-loop step against n, one panel per tier."""
    tiers = [t for t in TIERS if any(r["tier"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tiers), figsize=(5.5 * len(tiers), 4), squeeze=False)
    for ax, tier in zip(axes[0], tiers, strict=True):
        for name in dict.fromkeys(r["solver"] for r in rows if r["tier"] == tier):
            pts = [
                (r["n"], r["us_per_step"])
                for r in rows
                if r["solver"] == name and r["us_per_step"] and not r.get("failed_steps")
            ]
            if pts:
                ax.loglog(*zip(*pts, strict=True), "-o", ms=3, label=name)
        ax.set_xlabel("joints n (planar arm)")
        ax.set_ylabel("closed-loop µs per step")
        ax.set_title(f"tier: {tier} (preset high; steps with failures left out)", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
    return save(fig, path)


def plot_front(table: pd.DataFrame, path: Path) -> Path | None:
    """ns per QP against the worst (filled) and p99 (hollow) error, the front joined
    (``table``: :func:`rmpbench.report.bench.front_table`'s)."""
    if table.empty:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    for solver, sub in table.groupby("solver", sort=False):
        (line,) = ax.plot(sub["ns/QP"], sub["worst"].clip(lower=EXACT), "o", ms=4, label=solver)
        ax.plot(
            sub["ns/QP"],
            sub["p99"].clip(lower=EXACT),
            "o",
            ms=4,
            mfc="none",
            color=line.get_color(),
        )
    front = table[table["on front"]].sort_values("ns/QP")
    ax.step(front["ns/QP"], front["worst"].clip(lower=EXACT), where="post", color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ns per QP (warm, median)")
    ax.set_ylabel("‖x − x*‖∞: worst ●, p99 ○")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, alpha=0.3)
    return save(fig, path)
