"""The structured floor, explained with numbers: dual-newton's Newton steps per QP (the
histogram), line searches and regularized steps, ns per QP and its worst error on the
bench's streams, set against E47 on the same QPs: both solve the dual (14)-(16) of the RMP
QP, E47 with projection–contraction steps, dual-newton with exact generalized Newton steps
on the m multipliers (compiled tier, preset high, warm from the previous QP)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rmpbench.bench.measure import PRESET, STREAMS, bench_stream
from rmpbench.compiled.loop import solve_sequence
from rmpbench.presets import load_preset
from rmpbench.registry import get_solver
from rmpbench.stream import SubproblemStream
from rmpbench.structured import NAME
from rmpbench.structured.state import (
    COUNT_LINE_SEARCHES,
    COUNT_REGULARIZED,
    COUNT_SOLVES,
    COUNT_STEPS,
)
from rmpbench.words import Tier

#: Newton steps per QP counted one by one up to this; more are pooled ("≥ 4").
HISTOGRAM_MAX = 4


def newton_counts(stream: SubproblemStream, preset: str = PRESET) -> dict[str, float]:
    """One warm pass of dual-newton over ``stream`` with a fresh state: its cumulative
    counts (solves, Newton steps, line searches, regularized steps) and the per-QP steps."""
    arrays = stream.arrays(slice(None))
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    state = get_solver(NAME).state(n, m, load_preset(preset).settings_for(NAME), warm=True)
    U = np.zeros((K, n + m))
    st, it = np.zeros(K, dtype=np.int64), np.zeros(K, dtype=np.int64)
    solve_sequence(state, *arrays, U, st, it, np.zeros(K, dtype=np.int64), np.zeros(K), True, 0)
    c = state.counts
    out = {
        "QPs": int(c[COUNT_SOLVES]),
        "Newton steps": int(c[COUNT_STEPS]),
        "line searches": int(c[COUNT_LINE_SEARCHES]),
        "regularized steps": int(c[COUNT_REGULARIZED]),
    }
    for k in range(HISTOGRAM_MAX):
        out[f"QPs with {k} steps"] = int(np.sum(it == k))
    out[f"QPs with ≥ {HISTOGRAM_MAX} steps"] = int(np.sum(it >= HISTOGRAM_MAX))
    return out


def structured_study(streams: dict[str, SubproblemStream]) -> pd.DataFrame:
    """One row per stream: the share of QPs with an active bound, dual-newton's counts and
    histogram, its warm ns per QP and worst ‖x − x*‖∞ [rad/s], and E47's and
    daqp-compiled's iterations and ns per QP on the same QPs (all warm, compiled tier)."""
    rows = []
    for name, stream in streams.items():
        row: dict = {"stream": name, "QPs with an active bound": float(stream.active.any(1).mean())}
        row.update(newton_counts(stream))
        for solver in (NAME, "E47", "daqp-compiled"):
            b = bench_stream(stream, solver, warm=True, tier=Tier.COMPILED)
            row[f"{solver} iterations/QP"] = b["iterations_mean"]
            row[f"{solver} ns/QP"] = b["ns_per_qp"]["median"]
            row[f"{solver} worst ‖x−x*‖∞"] = b["worst_x_error"]
        rows.append(row)
    return pd.DataFrame(rows)


__all__ = ["HISTOGRAM_MAX", "STREAMS", "newton_counts", "structured_study"]
