"""The report's figures (matplotlib, PNG), drawn from the stored per-step data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.plpe.methods import METHODS
from rmpbench.report.plotting import plt, save
from rmpbench.words import LOOP_TIERS, TIERS


def _steps(out: Path, scenario: str, solver: str):
    """The stored per-step data of a closed loop: the compiled run where there is one."""
    from rmpbench.cases import Case, Kind, steps_file
    from rmpbench.store import load_npz

    for tier in LOOP_TIERS:
        path = out / steps_file(Case(Kind.TRACK, scenario, solver, tier))
        if path.is_file():
            data = load_npz(path)  # None, with a warning, when the file is damaged
            if data is not None:
                return data
    return None


def _first(out: Path, scenario: str, solvers: list[str]):
    for s in solvers:
        d = _steps(out, scenario, s)
        if d is not None:
            return s, d
    return None, None


def fig_paths(out: Path, scenarios: list[str], solvers: list[str]) -> Path | None:
    """Desired paths and the tracked end-effector in 3-D (the paper's Fig. 1)."""
    data = [(sc, *_first(out, sc, solvers)) for sc in scenarios]
    data = [d for d in data if d[2] is not None and d[2]["r_desired"].shape[1] == 3]
    if not data:
        return None
    fig = plt.figure(figsize=(4.2 * len(data), 4))
    for i, (sc, solver, d) in enumerate(data):
        ax = fig.add_subplot(1, len(data), i + 1, projection="3d")
        rd, ra = d["r_desired"], d["r_actual"]
        ax.plot(*rd.T, "k-", lw=1.0, label="desired $r_d$")
        ax.plot(*ra[::25].T, "r.", ms=1.5, label=f"tracked ({solver})")
        ax.set_title(sc, fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.legend(fontsize=7)
    return save(fig, out / "figures" / "paths.png")


def fig_drift_criterion(out: Path, pairs: list[tuple[str, str]], solver: str) -> Path | None:
    """Joint angles with λ = 0 and with λ = 4 (the paper's Fig. 2)."""
    rows = [(a, b, _steps(out, a, solver), _steps(out, b, solver)) for a, b in pairs]
    rows = [r for r in rows if r[2] is not None and r[3] is not None]
    if not rows:
        return None
    fig, axes = plt.subplots(len(rows), 2, figsize=(10, 3.2 * len(rows)), squeeze=False)
    for i, (off_name, on_name, off, on) in enumerate(rows):
        for j, (name, d) in enumerate(((off_name, off), (on_name, on))):
            ax = axes[i, j]
            ax.plot(d["t"], d["theta"], lw=1)
            drift = np.linalg.norm(d["theta"][-1] - d["theta"][0])
            ax.set_title(f"{name}: ‖θ(T) − θ(0)‖ = {drift:.2e} rad", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("θ [rad]")
        axes[i, 0].legend([f"θ{k + 1}" for k in range(off["theta"].shape[1])], fontsize=7, ncol=2)
    return save(fig, out / "figures" / f"drift_criterion_{solver}.png")


def fig_joints(out: Path, scenario: str, solver: str) -> Path | None:
    """Joint angles and velocities with their limits (the paper's Figs. 3 and 5)."""
    d = _steps(out, scenario, solver)
    if d is None:
        return None
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    n = d["theta"].shape[1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(n):
        col = colors[i % len(colors)]
        a.plot(d["t"], d["theta"][:, i], color=col, lw=1, label=f"θ{i + 1}")
        b.plot(d["t"][:-1], d["theta_dot"][:, i], color=col, lw=1, label=f"θ̇{i + 1}")
        span = d["theta"][:, i].max() - d["theta"][:, i].min()
        for lim in (d["q_min"][i], d["q_max"][i]):
            if abs(lim - d["theta"][:, i]).min() < max(0.25, 2 * span):
                a.axhline(lim, color=col, ls="--", lw=0.7)
    b.axhline(d["qd_max"].max(), color="k", ls="--", lw=0.7)
    b.axhline(d["qd_min"].min(), color="k", ls="--", lw=0.7)
    a.set_title(f"{scenario}, {solver}: joint angles (dashed: nearby limits)", fontsize=9)
    b.set_title("joint velocities (dashed: velocity limits)", fontsize=9)
    for ax, lab in ((a, "θ [rad]"), (b, "θ̇ [rad/s]")):
        ax.set_xlabel("t [s]")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7, ncol=2)
    return save(fig, out / "figures" / f"joints_{scenario}_{solver}.png")


def fig_errors(out: Path, scenario: str, solvers: list[str]) -> Path | None:
    """End-effector error ε = r_d − f(θ) over time, one panel per solver (Figs. 4, 6)."""
    data = [(s, _steps(out, scenario, s)) for s in solvers]
    data = [(s, d) for s, d in data if d is not None]
    if not data:
        return None
    cols = 3
    rows = int(np.ceil(len(data) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.6 * rows), squeeze=False, sharex=True)
    for ax, (s, d) in zip(axes.flat, data, strict=False):
        err = d["r_desired"] - d["r_actual"]
        for j, lab in enumerate("xyz"[: err.shape[1]]):
            ax.plot(d["t"], err[:, j], lw=0.8, label=f"ε{lab}")
        ax.set_title(f"{s}: max ‖ε‖ = {np.linalg.norm(err, axis=1).max():.2e} m", fontsize=9)
        ax.set_ylabel("ε [m]")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    for ax in axes.flat[len(data) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return save(fig, out / "figures" / f"errors_{scenario}.png")


def fig_solve_time(out: Path, scenario: str, tracking: pd.DataFrame) -> Path | None:
    """Per-step solve latency in closed loop, one panel per timing tier (a time is compared
    only with times of its own tier): p50 bar, p99 and max markers."""
    t = tracking[tracking.scenario == scenario].dropna(subset=["us_p50"])
    if t.empty:
        return None
    tiers = [tier for tier in TIERS if tier in set(t.tier)]
    widths = [max(2.5, 0.5 * int((t.tier == tier).sum()) + 1.5) for tier in tiers]
    fig, axes = plt.subplots(
        1,
        len(tiers),
        figsize=(sum(widths) + 1, 3.6),
        squeeze=False,
        gridspec_kw={"width_ratios": widths},
    )
    for ax, tier in zip(axes[0], tiers, strict=True):
        sub = t[t.tier == tier]
        x = np.arange(len(sub))
        colors = ["tab:blue" if s in METHODS else "tab:gray" for s in sub.solver]
        ax.bar(x, sub.us_p50, color=colors, label="p50")
        ax.plot(x, sub.us_p99, "k_", ms=14, label="p99")
        ax.plot(x, sub.us_max, "rv", ms=4, label="max")
        ax.set_yscale("log")
        ax.set_xticks(x, sub.solver, rotation=45, ha="right")
        ax.set_title(f"tier: {tier}", fontsize=9)
    axes[0, 0].set_ylabel("solve time per step [µs]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{scenario}: per-step solve time in closed loop (blue: PLPE methods)", fontsize=9)
    return save(fig, out / "figures" / f"solve_time_{scenario}.png")


def fig_overview(out: Path, rankings: dict[str, pd.DataFrame]) -> Path | None:
    """Heat map per timing tier: µs per step of each solver (rows, in ranking order) on each
    scenario (columns), coloured by the ratio to the scenario's fastest accepted solver in
    that tier; a cell marked ✗ does not count (answers outside success_tol, or a loop with
    unsolved steps; see rmpbench.verdict)."""
    tiers = [t for t, r in rankings.items() if not r.empty]
    if not tiers:
        return None
    heights = [max(1.5, 0.32 * len(rankings[t]) + 1.0) for t in tiers]
    fig, axes = plt.subplots(
        len(tiers),
        1,
        figsize=(9, sum(heights) + 0.6),
        squeeze=False,
        gridspec_kw={"height_ratios": heights},
    )
    for ax, tier in zip(axes[:, 0], tiers, strict=True):
        r = rankings[tier]
        cols = list(dict.fromkeys(sc for us in r["us"] for sc in us))
        values = np.array([[us.get(c, np.nan) for c in cols] for us in r["us"]], dtype=float)
        failed = np.array([[bool(rs.get(c)) for c in cols] for rs in r["reasons"]])
        accepted = np.where(failed, np.inf, np.where(np.isfinite(values), values, np.inf))
        best = np.min(accepted, axis=0, keepdims=True)  # inf: no accepted solver there
        fallback = np.min(np.where(np.isfinite(values), values, np.inf), axis=0, keepdims=True)
        ratio = values / np.where(np.isfinite(best), best, fallback)
        im = ax.imshow(np.log10(ratio), cmap="viridis_r", vmin=0, vmax=3, aspect="auto")
        for i in range(values.shape[0]):
            for j in range(values.shape[1]):
                if np.isfinite(values[i, j]):
                    ax.text(
                        j,
                        i,
                        f"{values[i, j]:.3g}" + (" ✗" if failed[i, j] else ""),
                        ha="center",
                        va="center",
                        fontsize=6.5,
                        color="white" if np.log10(ratio[i, j]) > 1.5 else "black",
                    )
        ax.set_xticks(range(len(cols)), [short_name(c) for c in cols], fontsize=7)
        ax.set_yticks(range(len(r)), r["solver"], fontsize=7)
        ax.set_title(
            f"tier: {tier} — µs per step (colour: × the scenario's best; ✗: charged)", fontsize=8
        )
        fig.colorbar(im, ax=ax, label="log10(× best)", shrink=0.8)
    return save(fig, out / "figures" / "overview.png")


def short_name(scenario: str) -> str:
    """A column header for a scenario ("four_petals_joint5_limit" → "4p j5")."""
    out = scenario.replace("four_petals", "4p").replace("five_star", "5★")
    out = out.replace("_joint5_limit", " j5").replace("_no_drift_criterion", " λ=0")
    return out.replace("_fast", " fast").replace("_", " ")
