"""Summary statistics used by the reports: one shifted geometric mean, whose shift and
failure charge are the run profile's ``sgm_shift`` and ``sgm_fail_time``."""

from __future__ import annotations

from functools import cache

import numpy as np


@cache
def _profile_run() -> dict:
    from rmpbench.data import data_dir, read_toml

    return read_toml(data_dir("solvers") / "run" / "default.toml")["run"]


def profile_sgm_shift() -> float:
    """The shift [s] of every shifted geometric mean of times: ``sgm_shift`` of the run
    profile's [run] table (solvers/run/default.toml; a run's own is in its config.json)."""
    return float(_profile_run()["sgm_shift"])


def profile_sgm_fail_time() -> float:
    """The time [s] charged to what did not pass, in every shifted geometric mean:
    ``sgm_fail_time`` of the run profile's [run] table."""
    return float(_profile_run()["sgm_fail_time"])


def shifted_geometric_mean(times, shift: float | None = None) -> float:
    """exp(mean(log(t + shift))) − shift [s]: qpbenchmark's shifted geometric mean of times
    [s]; ``shift`` [s] the run's, by default the run profile's (:func:`profile_sgm_shift`)."""
    shift = profile_sgm_shift() if shift is None else shift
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
