"""Where a run's time went (rmpbench.timeline): figures worked out by hand on a small cases
table, invariants on the committed reference run, and the stamps the worker wrapper takes."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rmpbench.report.timeline import markdown
from rmpbench.timeline import ALL, REPORT, timeline

REFERENCE = Path(__file__).resolve().parents[1] / "reports" / "reference" / "results"
NAN = float("nan")


def _case(kind, tier, timed, worker, start, end, task, **more) -> dict:
    pid = {"A": 1, "B": 2}.get(worker)
    return {
        "kind": kind, "tier": tier, "timed": timed, "host": "h",
        "worker": None if worker is None else f"tcp://{worker}", "pid": pid,
        "started_at": start, "ended_at": end, "task_seconds": task,
        "jit_seconds": more.pop("jit", 0.0), **more,
    }  # fmt: skip


def _cases() -> pd.DataFrame:
    """Worker A times; B does the untimed work. Epoch seconds from 1000. Two rows of an older
    rmpbench: no stamps, their end is ``finished`` (00:17:01 = 1021 s, 00:17:03 = 1023 s)
    and their start task_seconds before; one task failed before it returned (no worker)."""
    rows = [
        _case("warmup", "", False, "A", 1000.0, 1010.0, 10.0, jit=9.0),
        _case("warmup", "", False, "B", 1000.0, 1008.0, 8.0, jit=7.0),
        _case("stream", "", False, "B", 1008.0, 1011.0, 3.0),
        _case("track", "compiled", True, "A", 1010.0, 1014.0, 4.0, jit=1.0,
              measured_seconds=3.0, total_time=3.0),
        _case("track", "compiled", True, "A", 1014.0, 1016.0, 2.0,
              measured_seconds=1.5, total_time=1.5),
        _case("xval", "compiled", True, "A", 1016.0, 1020.0, 4.0, measured_seconds=2.0,
              time_median=1e-3, problems=1000),
        _case("xval", "compiled", False, "B", 1011.0, 1013.0, 2.0, measured_seconds=NAN),
        # older records: measured from total_time (0.4 s) and time_median × problems (1.5 s)
        _case("track", "python-api", True, "A", NAN, NAN, 0.5, total_time=0.4,
              finished="1970-01-01T00:17:01+00:00"),
        _case("xval", "python-api", True, "A", NAN, NAN, 2.0, time_median=1e-3,
              problems=1500, finished="1970-01-01T00:17:03+00:00"),
        # a time limit: no worker, no task seconds, a finish long after the rest
        _case("track", "compiled", True, None, NAN, NAN, NAN, total_time=NAN,
              finished="1970-01-01T00:17:10+00:00"),
    ]  # fmt: skip
    return pd.DataFrame(rows)


def test_phases_by_hand() -> None:
    tl = timeline(_cases(), report_seconds=5.0)
    p = tl.phases.set_index(["phase", "kind"])
    # the cases span 1000 s to 1023 s (the failed task has no start: not counted)
    assert tl.wall_s == pytest.approx(23.0)
    assert tl.estimated
    w = tl.workers.set_index("worker")
    assert list(w.index) == ["timing", "worker 2"]
    # A: 10 + 4 + 2 + 4 + 0.5 + 2 = 22.5 s busy; B: 8 + 3 + 2 = 13 s
    assert w.loc["timing", "busy_s"] == pytest.approx(22.5)
    assert w.loc["worker 2", "busy_s"] == pytest.approx(13.0)
    assert w.loc["timing", "idle_share"] == pytest.approx(0.5 / 23)
    assert w.loc["worker 2", "idle_share"] == pytest.approx(10 / 23)
    # measured: 3 + 1.5 + 2 + 0.4 + 1.5 = 8.4 s of A's 22.5 s
    assert tl.share == pytest.approx(8.4 / 22.5)
    expected = {  # (phase, kind): cases, wall, busy A, busy B, jit, measured, share
        ("JIT warm-ups", "warmup"): (2, 10.0, 10.0, 8.0, 16.0, 0.0, 0.0),
        ("timed loops", "track compiled"): (3, 6.0, 6.0, 0.0, 1.0, 4.5, 0.75),
        ("timed loops", "track python-api"): (1, 0.5, 0.5, 0.0, 0.0, 0.4, 0.8),
        ("timed stream passes", "xval compiled"): (1, 4.0, 4.0, 0.0, 0.0, 2.0, 0.5),
        ("timed stream passes", "xval python-api"): (1, 2.0, 2.0, 0.0, 0.0, 1.5, 0.75),
        ("untimed work", "xval compiled"): (1, 2.0, 0.0, 2.0, 0.0, 0.0, NAN),
        ("untimed work", "stream"): (1, 3.0, 0.0, 3.0, 0.0, 0.0, NAN),
        (ALL, ""): (10, 23.0, 22.5, 13.0, 17.0, 8.4, 8.4 / 22.5),
    }
    assert list(p.index) == [*list(expected)[:-1], (REPORT, "client"), (ALL, "")]
    cols = ["cases", "wall_s", "busy_s timing", "busy_s worker 2", "jit_s", "measured_s", "share"]
    for key, values in expected.items():
        got = p.loc[key, cols].to_numpy(dtype=float)
        np.testing.assert_allclose(got, values, atol=1e-12, err_msg=str(key))
    assert p.loc[(REPORT, "client"), "wall_s"] == 5.0


def test_markdown_states_the_figures() -> None:
    text = markdown(timeline(_cases(), report_seconds=5.0))
    assert "| all cases" in text and "37.3 %" in text  # 8.4 / 22.5
    assert "timing 2.2 %, worker 2 43.5 %" in text  # 0.5 / 23, 10 / 23
    assert "estimated" in text


def test_no_stamps_and_no_timed_case() -> None:
    """An untimed sweep: no timing worker, so no share; no stamp at all: no wall."""
    cases = _cases()
    cases = cases[~cases["timed"]].drop(columns=["started_at", "ended_at"])
    tl = timeline(cases)
    assert np.isnan(tl.share) and np.isnan(tl.wall_s)
    assert not tl.workers["timing"].any()
    assert tl.phases["measured_s"].sum() == 0.0


@pytest.mark.skipif(not (REFERENCE / "cases.parquet").is_file(), reason="no reference run")
def test_reference_run_invariants() -> None:
    cases = pd.read_parquet(REFERENCE / "cases.parquet")
    tl = timeline(cases)
    rows = tl.phases[~tl.phases["phase"].isin([REPORT, ALL])]
    busy_cols = [c for c in tl.phases.columns if c.startswith("busy_s ")]
    assert len(busy_cols) == len(tl.workers) == 2
    # every case in one row; each worker's busy seconds split over the rows without loss
    assert rows["cases"].sum() == len(cases)
    for col, worker in zip(busy_cols, tl.workers["worker"], strict=True):
        assert col == f"busy_s {worker}"
        total = tl.workers.set_index("worker").loc[worker, "busy_s"]
        assert rows[col].sum() == pytest.approx(total, rel=1e-12)
    # and as the workers table of the run (results.workers_table) has them
    stored = pd.read_parquet(REFERENCE / "workers.parquet")["busy_s"]
    assert sorted(tl.workers["busy_s"]) == pytest.approx(sorted(stored), rel=1e-12)
    # no worker is busy longer than the wall time (stamps to the second: 1 s of slack)
    for col in busy_cols:
        assert (rows[col] <= rows["wall_s"] + 1.0).all(), col
    assert (tl.workers["busy_s"] <= tl.wall_s).all()
    shares = tl.phases["share"].dropna()
    assert ((shares >= 0) & (shares <= 1)).all() and 0 < tl.share < 1
    assert ((tl.workers["idle_share"] >= 0) & (tl.workers["idle_share"] <= 1)).all()
    # measured seconds only where the timing worker was busy, and never more than that
    timing = f"busy_s {tl.workers.loc[tl.workers['timing'], 'worker'].item()}"
    assert (rows["measured_s"] <= rows[timing] + 1e-9).all()
    assert rows.loc[rows["phase"] == "untimed work", "measured_s"].eq(0).all()


def test_worker_wrapper_stamps_the_task() -> None:
    from rmpbench.engine.worker import run_task

    before = time.time()
    out = run_task(lambda: {"row": {}}, ())
    after = time.time()
    w = out["worker"]
    assert before <= w["started_at"] <= w["ended_at"] <= after  # seconds since the epoch
    assert w["ended_at"] - w["started_at"] == pytest.approx(w["task_seconds"], abs=1e-6)


def test_eta_by_hand() -> None:
    from rmpbench.cases import Case, Kind
    from rmpbench.timeline import Eta

    loop = Case(Kind.TRACK, "s", "E47", "compiled", timed=True)
    loop_api = Case(Kind.TRACK, "s", "E47", "python-api", timed=True)
    xval = Case(Kind.XVAL, "s", "E47", timed=True)
    stream = Case(Kind.STREAM, "s", timed=False)
    cases = [loop] * 4 + [loop_api] + [xval] * 2 + [stream] * 3
    eta = Eta(cases, jobs=2, loop_budget=2.0, xval_budget=5.0, stream_prior=5.0)
    # nothing seen: the budgets; timed 5 × 2 + 2 × 5 = 20 s, untimed 3 × 5 = 15 s beside
    assert eta.seconds() == pytest.approx(20.0)
    eta.done(loop, 0.5)  # loops now 0.5 s each, the python-api one too (same phase)
    # timed 3 × 0.5 + 1 × 0.5 + 2 × 5 = 12 s; untimed 15 s, on the one other worker
    assert eta.seconds() == pytest.approx(15.0)
    eta.done(stream, 1.0)  # untimed 2 × 1 = 2 s
    assert eta.seconds() == pytest.approx(12.0)
    eta.done(xval, 2.0)  # timed 2 + 1 × 2 = 4 s
    assert eta.seconds() == pytest.approx(4.0)
    eta.done(loop_api, None)  # failed before it returned: counted, not seen
    assert eta.seconds() == pytest.approx(3.5)  # 3 × 0.5 + 2
    one = Eta(cases, jobs=1, loop_budget=2.0, xval_budget=5.0, stream_prior=5.0)
    assert one.seconds() == pytest.approx(35.0)  # 20 + 15, all on one worker
