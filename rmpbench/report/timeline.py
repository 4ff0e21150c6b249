"""Where the time went (:mod:`rmpbench.timeline`) as a small Markdown table and two sentences:
the end of report.md (and so of report.html) and of ``rmpbench run``'s console output."""

from __future__ import annotations

import math

import pandas as pd

from rmpbench.timeline import Timeline


def _seconds(value: object) -> str:
    return "" if not isinstance(value, int | float) or not math.isfinite(value) else f"{value:.1f}"


def _percent(value: object) -> str:
    if not isinstance(value, int | float) or not math.isfinite(value):
        return ""
    return f"{100 * value:.1f} %"


def table(tl: Timeline) -> pd.DataFrame:
    """The phases of ``tl`` as text cells: seconds to 0.1 s, the share in percent, blank
    where there is nothing to say."""
    out = pd.DataFrame({"phase": tl.phases["phase"], "kind": tl.phases["kind"]})
    out["cases"] = [("" if pd.isna(n) else str(int(n))) for n in tl.phases["cases"]]
    out["wall s"] = tl.phases["wall_s"].map(_seconds)
    for col in [c for c in tl.phases.columns if c.startswith("busy_s ")]:
        out[f"busy s: {col.removeprefix('busy_s ')}"] = tl.phases[col].map(_seconds)
    out["compiling s"] = tl.phases["jit_s"].map(_seconds)
    out["measured s"] = tl.phases["measured_s"].map(_seconds)
    out["measured share"] = tl.phases["share"].map(_percent)
    return out


def sentences(tl: Timeline) -> list[str]:
    """What the table says in words: the timing worker's measured share, each worker's
    idle share, and how the seconds were taken."""
    lines = []
    timing = tl.workers[tl.workers["timing"]]
    if not timing.empty and math.isfinite(tl.share):
        busy = float(timing["busy_s"].sum())
        lines.append(
            f"The timing worker spent {_percent(tl.share)} of its busy {busy:.1f} s inside the "
            "measured loops and passes; the rest went to compiling, warm-up steps, second "
            "passes that time each step and I/O."
        )
    if not tl.workers.empty and math.isfinite(tl.wall_s):
        idle = ", ".join(
            f"{w.worker} {_percent(w.idle_share)}" for w in tl.workers.itertuples(index=False)
        )
        lines.append(
            f"Idle share of each worker over the {tl.wall_s:.1f} s of the cases (first start "
            f"to last end): {idle}."
        )
    if tl.estimated:
        lines.append(
            "Some records predate the cases' start and end stamps: their wall seconds are "
            "estimated from when the client stored them (to the second)."
        )
    return lines


def _text(tl: Timeline) -> str:
    cells = table(tl)
    align = ["left", "left", *["right"] * (cells.shape[1] - 2)]
    return cells.to_markdown(index=False, disable_numparse=True, colalign=align)


def markdown(tl: Timeline, heading: str = "##") -> str:
    """The section that ends report.md."""
    lines = [
        f"{heading} Where the time went\n",
        "Per phase and case kind: wall seconds (first start to last end of its cases; the "
        "report: its writing up to this table), busy seconds of each worker (its cases' task "
        "seconds), the seconds numba compiled inside them, the seconds inside the measured "
        "loops and passes, and their share of the timing worker's busy seconds.\n",
        _text(tl) + "\n",
        *[f"- {line}" for line in sentences(tl)],
    ]
    return "\n".join(lines) + "\n"


def console(tl: Timeline) -> str:
    """The same for the console: the table and the sentences, as plain text."""
    lines = ["where the time went:", _text(tl)]
    return "\n".join(lines + sentences(tl))
