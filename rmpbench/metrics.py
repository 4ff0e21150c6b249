"""Summary statistics used by the reports."""

from __future__ import annotations

import numpy as np


def shifted_geometric_mean(times, shift: float) -> float:
    """exp(mean(log(t + shift))) − shift: qpbenchmark's shifted geometric mean [s]."""
    t = np.asarray(times, dtype=np.float64)
    if t.size == 0:
        return float("nan")
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def percentiles(values, qs=(50, 99)) -> dict[str, float]:
    """p50, p99 and max of the finite entries of ``values`` (NaN when there are none)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    out = {f"p{q}": float(np.percentile(v, q)) if v.size else float("nan") for q in qs}
    out["max"] = float(np.max(v)) if v.size else float("nan")
    return out
