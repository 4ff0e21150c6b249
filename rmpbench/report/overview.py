"""The report's first screen, rendered from a :class:`rmpbench.verdict.Verdict`: the verdict
per tier as sentences, the rankings and the time–accuracy front as tables.

Nothing here decides anything: :func:`rmpbench.verdict.verdict` chose the accuracy, the host,
the rankings and the front; this module only puts them into words.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.front import EXACT
from rmpbench.report.figures import short_name
from rmpbench.text import md_code, strip_control
from rmpbench.verdict import FAIL_US, SHIFT_US, TierVerdict, Verdict, structured_floor
from rmpbench.words import TIERS, Family, Tier

_TIER_WORDS = {
    Tier.COMPILED: "no Python per step",
    Tier.SOLVER_INTERNAL: "by the solver's own clock",
    Tier.PYTHON_API: "through a Python API",
}


def family_note(family: str | None) -> str:
    """A label for families a reader must not take for off-the-shelf solvers."""
    if family == Family.STRUCTURED:
        return " (structured: uses diagonal H, bounds and the m equality rows)"
    return ""


def code(name: str, markdown: bool = True) -> str:
    """``name`` as a Markdown code span that no character of it can break
    (:func:`rmpbench.text.md_code`), or as plain text without control characters."""
    return md_code(name) if markdown else strip_control(name)


def _ratio(x: float) -> str:
    """1.37 → "1.4", 13.7 → "14", 248 → "248"."""
    return f"{x:.2g}" if x < 100 else f"{x:.0f}"


def sentence(v: Verdict, tv: TierVerdict, markdown: bool = True) -> str:
    """One tier's verdict as a sentence: the accuracy and the closed-loop rule it holds at,
    the fastest ranked solver with its time, the next ones with their ratios, the
    structured floor, and the solvers not ranked with the first reason."""
    tier = f"**{tv.tier}**" if markdown else str(tv.tier)
    return f"{tier} ({_TIER_WORDS[tv.tier]}): " + _body(v, tv, markdown, len(v.scenarios)) + "."


def class_sentence(v: Verdict, tier: str, markdown: bool = True) -> str:
    """One tier's verdict per QP class (a run with scenarios of both, rmpbench.task):
    "compiled (…): equality form (7 scenarios): at …; cost form (1 scenario): at …"."""
    head = f"**{tier}**" if markdown else str(tier)
    parts = []
    for form, tiers in v.classes.items():
        if tier not in tiers:
            continue
        count = len(v.class_scenarios[form])
        what = f"{form} form ({count} scenario{'s' if count != 1 else ''})"
        parts.append(f"{what}: " + _body(v, tiers[tier], markdown, count))
    return f"{head} ({_TIER_WORDS[tier]}): " + "; ".join(parts) + "."


def _body(v: Verdict, tv: TierVerdict, markdown: bool, scenarios: int) -> str:
    """A verdict without its tier: the accuracy over ``scenarios`` scenarios, the fastest,
    the runners-up, the floor, the solvers not ranked."""
    c = lambda name: code(name, markdown)  # noqa: E731
    head = f"at {v.accuracy.words(scenarios)}, "
    head += f"with {v.accuracy.loop_words()} in each closed loop, "
    if tv.fastest is None:
        line = head + "no solver of this tier meets that accuracy on every scenario"
    else:
        best, us = tv.fastest
        line = (
            head
            + f"the fastest is {c(best)}{family_note(v.families.get(best))} at {us:.3g} µs per step"
        )
        if tv.runners_up:
            line += ", then " + ", ".join(f"{c(s)} (×{_ratio(x)})" for s, x in tv.runners_up)
        line += _floor_words(v, tv, c)
    if tv.unranked:
        shown = ", ".join(f"{c(s)} ({why})" for s, why in tv.unranked[:3])
        more = len(tv.unranked) - 3
        line += f". Not ranked: {shown}" + (
            f", and {more} more (see the rankings)" if more > 0 else ""
        )
    return line


def _floor_words(v: Verdict, tv: TierVerdict, c) -> str:
    """How the fastest general solver reads against the structured floor ("" without one)."""
    if tv.floor is None or tv.fastest is None:
        return ""
    general, us, ratio = tv.floor
    if tv.fastest[0] == general:
        return f"; the structured method takes ×{_ratio(1 / ratio)} its time"
    return (
        f"; the fastest general solver is {c(general)} at {us:.3g} µs per step, "
        f"×{_ratio(ratio)} the structured floor"
    )


def sentences(v: Verdict, markdown: bool = True) -> list[str]:
    """The verdict, one sentence per tier (Markdown, or plain text for a console); a merged
    run's sentences first say whose rows they rank."""
    if v.classes:  # scenarios of both QP classes: the verdict per class
        lines = [class_sentence(v, t, markdown) for t in TIERS if t in v.tiers]
    else:
        lines = [sentence(v, v.tiers[t], markdown) for t in TIERS if t in v.tiers]
    if len(v.hosts) > 1 and lines:
        host = code(v.host or "", markdown)
        hosts = f"{len(v.hosts)} hosts in this run; the appendix lists every host's"
        lines.insert(0, f"Times, closed loops and answers of host {host} only ({hosts}).")
    return lines


def ranking_table(ov: Verdict, tier: str, form: str | None = None) -> pd.DataFrame:
    """One tier's ranking as a table: µs per step on each scenario (✗: charged, †: the
    loop's first steps only), the charged shifted geometric mean, × best, × floor (relative
    to the tier's ranked structured method, where there is one) and why a solver is not
    ranked; ``form``: that QP class's ranking (a run with both, ``ov.classes``)."""
    if form is not None:
        tv = ov.classes.get(form, {}).get(tier)
        r = None if tv is None else tv.ranking
    else:
        r = ov.rankings.get(tier)
    if r is None or r.empty:
        return pd.DataFrame()
    scenarios = list(dict.fromkeys(sc for us in r["us"] for sc in us))
    floor = structured_floor(r[r["ranked"]], ov.families)
    rows = []
    for x in r.itertuples():
        row = {"solver": x.solver + ("ˢ" if family_note(ov.families.get(x.solver)) else "")}
        for sc in scenarios:
            us = x.us.get(sc, np.nan)
            mark = " ✗" if x.reasons.get(sc) else ""
            mark += " †" if (tier, x.solver, sc) in ov.sampled else ""
            row[short_name(sc)] = ("–" if not np.isfinite(us) else f"{us:.3g}") + mark
        row["SGM µs/step"] = f"{x.sgm_us:.3g}"
        row["× best"] = f"{x.x_best:.3g}" if np.isfinite(x.x_best) else "–"
        if np.isfinite(floor):
            row["× floor"] = f"{x.sgm_us / floor:.3g}" if x.ranked else "–"
        row["ranked"] = "yes" if x.ranked else f"no: {x.reason}"
        rows.append(row)
    return pd.DataFrame(rows)


def front_table(ov: Verdict, preset: str) -> pd.DataFrame:
    """The members of each tier's time–accuracy front."""
    f = ov.front
    if f.empty:
        return pd.DataFrame()
    members = f[f["on_front"]]
    return pd.DataFrame(
        {
            "tier": members["tier"],
            "solver": members["solver"],
            "setting": [p or f"preset={preset}" for p in members["point"]],
            "µs/step (SGM)": [f"{v:.3g}" for v in members["us"]],
            "worst ‖x−x*‖∞": [f"{v:.1e}" for v in members["err_worst"]],
            "p99 ‖x−x*‖∞": [f"{v:.1e}" for v in members["err_p99"]],
            "answers within success_tol": [f"{v:.1%}" for v in members["success"]],
        }
    ).reset_index(drop=True)


def legend(ov: Verdict) -> str:
    """How to read the rankings."""
    acc = ov.accuracy
    return (
        "Every scenario of the run counts for every solver of a tier. A scenario counts when "
        f"the closed loop has a record and a time, with {acc.loop_words()} (a step the check "
        "found inaccurate was still applied; a failed step was not), and at least "
        f"{acc.share:.0%} of the scenario's stream QPs were answered within "
        f"‖x − x*‖∞ ≤ {acc.tol:.0e} of the verified optimum; otherwise it is marked ✗ (– where "
        f"there is no time: a missing record, an error or a failed loop) and charged "
        f"{FAIL_US:g} µs (qpbenchmark's rule: an inaccurate answer is not a fast answer). "
        f"Solvers are ranked by the shifted geometric mean over the scenarios (shift "
        f"{SHIFT_US:g} µs); those not ranked follow, with the reason. In the solver-internal "
        "tier a time by a wrapper's clock (qpsolvers' timer around a solver that reports no "
        "solve time of its own) is not ranked beside the solvers' own clocks. †: the loop was "
        "projected past the run's time budget, or stopped at it, and ran its first steps only "
        "(the µs per step of those steps). ˢ: a structured method (it uses the RMP QP's "
        "diagonal H, bounds and m equality rows), labelled so that no one takes it for an "
        "off-the-shelf solver; × floor reads each solver against it. Errors below "
        f"{EXACT:.0e} count as exact on the front."
    )
