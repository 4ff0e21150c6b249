"""The time–accuracy front as a figure: one panel per tier, µs per step against ‖x − x*‖∞."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.front import EXACT
from rmpbench.report.plotting import plt, save
from rmpbench.words import TIERS

_FAMILY_COLOURS = {
    "plpe": "tab:blue",
    "structured": "tab:red",
    "c-library": "tab:green",
    "c-abi": "tab:olive",
    "numba-plugin": "tab:olive",
}


def _colour(family: str | None) -> str:
    return _FAMILY_COLOURS.get(family or "", "tab:gray")


def fig_fronts(points: pd.DataFrame, families: dict[str, str], folder: Path) -> dict[str, Path]:
    """One figure per tier (figures/front_<tier>.png), in the tiers' order."""
    out = {}
    for tier in (t for t in TIERS if t in set(points["tier"])):
        path = folder / f"front_{tier}.png"
        out[str(tier)] = fig_front(points[points["tier"] == tier], families, tier, path)
    return out


def fig_front(points: pd.DataFrame, families: dict[str, str], tier: str, path: Path) -> Path:
    """One tier's front: each (solver, setting) at its µs per step (x, log) and its worst
    (filled) and p99 (hollow) ‖x − x*‖∞ over the streams (y, log; below 1e-14 drawn at
    1e-14); the front's members joined by a step line and named. Points whose loop had
    unsolved steps are crossed out."""
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    sub = points[np.isfinite(points["err_worst"]) & (points["us"] > 0)]
    if sub.empty:  # nothing to draw on log axes: every point's answers were dropped
        ax.text(
            0.5, 0.5, "no point with a finite error and time", ha="center", transform=ax.transAxes
        )
        ax.set_title(f"tier {tier}: the time–accuracy front", fontsize=9)
        return save(fig, path)
    worst = np.maximum(sub["err_worst"].to_numpy(float), EXACT)
    p99 = np.maximum(sub["err_p99"].to_numpy(float), EXACT)
    colours = [_colour(families.get(s)) for s in sub["solver"]]
    ax.scatter(sub["us"], worst, c=colours, s=18, zorder=3)
    ax.scatter(sub["us"], p99, facecolors="none", edgecolors=colours, s=18, zorder=2)
    bad = ~sub["clean"].to_numpy(bool)
    ax.scatter(sub["us"][bad], worst[bad], marker="x", c="k", s=30, zorder=4)
    front = sub[sub["on_front"]].sort_values("us")
    if not front.empty:
        fy = np.maximum(front["err_worst"].to_numpy(float), EXACT)
        ax.step(front["us"], fy, where="post", color="k", lw=0.8, zorder=1)
        for x, y, s, p in zip(front["us"], fy, front["solver"], front["point"], strict=True):
            ax.annotate(
                f"{s} {p}".strip(), (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points"
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("µs per closed-loop step (shifted geometric mean)")
    ax.set_ylabel("‖x − x*‖∞ over the streams: worst ●, p99 ○")
    ax.set_title(f"tier {tier}: the time–accuracy front (lower left is better)", fontsize=9)
    ax.grid(True, which="major", alpha=0.3)
    handles = [
        plt.Line2D([], [], marker="o", ls="", color=c, label=f)
        for f, c in {**_FAMILY_COLOURS, "other": "tab:gray"}.items()
        if f in set(families.values()) or f == "other"
    ]
    ax.legend(handles=handles, fontsize=7, loc="upper right")
    return save(fig, path)
