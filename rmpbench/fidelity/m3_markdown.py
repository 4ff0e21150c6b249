"""The M3 study as a Markdown section: the measurements, the ranking against Tables II and V,
and the conclusion, all computed from the study's table."""

from __future__ import annotations

import pandas as pd

from rmpbench.fidelity.m3_study import MAX_RUNS, MIN_TIMED, RATIO_FACTOR, m3_conclusion, m3_ranking
from rmpbench.fidelity.readings import M3_DENOMINATORS


def m3_markdown(df: pd.DataFrame) -> str:
    """M3's readings as a Markdown section: the measurements, the ranking against Tables II
    and V, and the conclusion, all computed from ``df`` (see :func:`m3_readings`)."""
    rank = m3_ranking(df)
    concl = m3_conclusion(df)
    tau = ", ".join(f"{v:g}" for v in sorted(df.tau_ms.unique()))
    shown = df[
        [
            "scenario",
            "preset",
            "method",
            "denominator",
            "total_iterations",
            "iterations_mean",
            "failed_steps",
            "time_s",
            "runs",
            "time_vs_E47",
            "drift_norm",
            "max_position_error",
        ]
    ]
    parts = [
        "## M3's step length (eq. (24)): four readings against Tables II and V\n",
        "Eq. (24): Q = I + M⁻¹, ρ = ‖e‖² / ‖(I+M⁻¹)e‖²_{I+M⁻¹}. Readings of the denominator "
        "(v = (I+M⁻¹)e): "
        + "; ".join(f"{k}: {v}" for k, v in M3_DENOMINATORS.items())
        + f". Closed loop in the compiled tier, τ = {tau} ms, warm-started; time_s is the "
        f"median of `runs` timed runs after a warm-up (at least 3; short runs are repeated "
        f"until {MIN_TIMED:g} s is timed, at most {MAX_RUNS}); time_vs_E47 is the time over "
        "E47's on the same path and preset. Preset paper stops at ‖e‖₂ ≤ 1e-3 (Algorithm 1), high "
        "at 1e-10.\n",
        shown.to_markdown(index=False, floatfmt=".4g") + "\n",
        "Ranking by time (M3 = the reading; paper: mean of Tables II and V's five runs):\n",
        rank.to_markdown(index=False, floatfmt=".3g") + "\n",
    ]
    sentences = [_conclusion(rank, preset, c) for preset, c in concl.items()]
    parts.append("**Conclusion.** " + " ".join(sentences) + "\n")
    return "\n".join(parts)


def _conclusion(rank: pd.DataFrame, preset: str, c: dict) -> str:
    """One preset's sentence of the conclusion."""
    sub = rank[rank.preset == preset]
    closest = c["closest"]
    ratios = ", ".join(
        f"{r.scenario} {r.M3_vs_E47:.3g}× (paper {r.paper_M3_vs_E47:.3g}×, rank {r.M3_rank} of 6)"
        for r in sub[sub.reading == closest].itertuples()
    )
    if c["reproduces"]:
        head = f"At preset {preset}, {', '.join(c['reproduces'])} reproduce(s) the paper"
    else:
        head = f"At preset {preset}, no reading reproduces the paper"
    same = sub[sub.same_order]
    order_note = (
        "the full order of the six matches the paper's for "
        + ", ".join(f"{r.reading} on {r.scenario}" for r in same.itertuples())
        if len(same)
        else "the full order of the six matches the paper's for no reading and path"
    )
    place = ", ".join(c["rank_as_paper"]) or "no reading"
    return (
        f"{head} (M3 in the paper's place, {sub.paper_M3_rank.iloc[0]} of 6, on both "
        f"paths and M3/E47 within {RATIO_FACTOR:g}× of the paper's on both). M3 takes "
        f"the paper's place on both paths with {place}; the closest in M3/E47 is "
        f"{closest}: {ratios}; {order_note}."
    )
