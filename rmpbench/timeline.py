"""Where a run's time went, from its cases table: per phase and case kind, the wall seconds,
the busy seconds of each worker, and the share of the timing worker's busy time spent inside
the measured loops and passes.

The phases: the JIT warm-ups (kind ``warmup``), the timed closed loops (``track``), the timed
stream passes (``xval``), the untimed work (the streams, untimed cross-validation and loops)
and the report (written by the client, not a worker; its seconds are in the run folder's
:data:`REPORT_FILE`).

- A case's wall stamps are its ``started_at`` and ``ended_at`` ([s] since the epoch, taken by
  the worker); a record without them (older runs) ends at ``finished`` (when the client
  stored it, to the second) and starts ``task_seconds`` before: such stamps are estimated.
- A worker's busy seconds are the sum of its cases' ``task_seconds``; its idle share is
  1 − busy / the run's wall (first case start to last case end).
- A timed case's measured seconds are its ``measured_seconds`` (the loop's ``total_time``;
  the pass's per-QP solve times summed), else, in older records, the loop's ``total_time``
  and the pass's ``time_median`` × its QPs solved. Everything else a case does (compiling,
  the warm-up steps, a second pass that times each step, the I/O) is outside them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.words import Kind, Tier

JIT, LOOPS, PASSES, UNTIMED, REPORT = (
    "JIT warm-ups",
    "timed loops",
    "timed stream passes",
    "untimed work",
    "report",
)
#: The phases, in the order of the table.
PHASES = (JIT, LOOPS, PASSES, UNTIMED, REPORT)
#: The run folder's file holding the report's seconds (``{"report_seconds": s}``).
REPORT_FILE = "timeline.json"
_KIND_ORDER = {Kind.WARMUP: 0, Kind.TRACK: 1, Kind.XVAL: 2, Kind.STREAM: 3}
_TIER_ORDER = {Tier.COMPILED: 0, Tier.PYTHON_API: 1}
#: The row of the whole run's cases.
ALL = "all cases"


def phase_of(kind: str, timed: bool) -> str:
    """The phase of a case of ``kind`` (timed or not)."""
    if kind == Kind.WARMUP:
        return JIT
    if timed and kind == Kind.TRACK:
        return LOOPS
    if timed and kind == Kind.XVAL:
        return PASSES
    return UNTIMED


def stamps(cases: pd.DataFrame) -> tuple[pd.DataFrame, bool]:
    """Each case's ``start`` and ``end`` [s since the epoch] (both NaN when either is unknown:
    a task that failed before it returned has no task seconds), and whether some were
    estimated from ``finished`` and ``task_seconds`` (records without stamps)."""
    n = len(cases)
    start = _column(cases, "started_at")
    end = _column(cases, "ended_at")
    known = np.isfinite(start) & np.isfinite(end)
    if "finished" in cases and not known.all():
        done = pd.to_datetime(cases["finished"], utc=True, format="ISO8601", errors="coerce")
        epoch = pd.Timestamp(0, tz="UTC")
        finished = (done - epoch).dt.total_seconds().to_numpy(dtype=float)
        task = _column(cases, "task_seconds")
        end = np.where(known, end, finished)
        start = np.where(known, start, finished - task)
    whole = np.isfinite(start) & np.isfinite(end)  # a case without a start has no span
    start, end = np.where(whole, start, np.nan), np.where(whole, end, np.nan)
    estimated = bool((~known & whole).any())
    frame = pd.DataFrame({"start": start, "end": end}, index=cases.index[:n])
    return frame, estimated


def _column(cases: pd.DataFrame, name: str) -> np.ndarray:
    if name not in cases:
        return np.full(len(cases), np.nan)
    return pd.to_numeric(cases[name], errors="coerce").to_numpy(dtype=float)


def measured_seconds(cases: pd.DataFrame) -> np.ndarray:
    """[s] Each case's time inside its measured loop or pass (0 for an untimed case, a
    warm-up, or a case that measured nothing)."""
    kind = cases["kind"].astype(str).to_numpy()
    timed = cases["timed"].fillna(False).astype(bool).to_numpy() if "timed" in cases else 0
    own = _column(cases, "measured_seconds")
    loop = _column(cases, "total_time")
    passes = _column(cases, "time_median") * _column(cases, "problems")
    older = np.where(kind == Kind.TRACK, loop, np.where(kind == Kind.XVAL, passes, np.nan))
    value = np.where(np.isfinite(own), own, older)
    counted = (timed != 0) & np.isin(kind, [Kind.TRACK, Kind.XVAL]) & np.isfinite(value)
    return np.where(counted, value, 0.0)


@dataclass(frozen=True)
class Timeline:
    """Where a run's time went (:func:`timeline`).

    Attributes:
        phases: one row per phase and case kind (``kind``: record kind and tier), then the
            report and :data:`ALL`: ``cases``, ``wall_s`` (first start to last end of its
            cases), ``busy_s <worker>`` per worker, ``jit_s`` (numba compiling inside),
            ``measured_s`` and ``share`` (measured / the timing workers' busy seconds).
        workers: per worker: its label, process, host, whether it is a timing worker (ran
            a timed case), cases, ``busy_s`` and ``idle_share`` over :attr:`wall_s`.
        wall_s: [s] the run's cases, first start to last end.
        report_s: [s] the report's writing (NaN when not known).
        share: the timing workers' busy share inside the measured loops and passes.
        estimated: some stamps were estimated from ``finished`` (to the second).
    """

    phases: pd.DataFrame
    workers: pd.DataFrame
    wall_s: float
    report_s: float
    share: float
    estimated: bool


def _workers(df: pd.DataFrame, wall: float) -> pd.DataFrame:
    """Per worker process (rows of ``df`` with a worker): label, role, busy, idle share."""
    g = df.groupby("process", sort=False)
    out = pd.DataFrame(
        {
            "host": g["host"].first(),
            "timing": g["timed"].any(),
            "first": g["start"].min(),
            "cases": g.size(),
            "busy_s": g["task_seconds"].sum(),
        }
    )
    out = out.sort_values(["timing", "first"], ascending=[False, True], na_position="last")
    timing = int(out["timing"].sum())
    labels = [
        ("timing" if timing == 1 else f"timing {i + 1}") if t else f"worker {i + 1}"
        for i, t in enumerate(out["timing"])
    ]
    out.insert(0, "worker", labels)
    out["idle_share"] = 1.0 - out["busy_s"] / wall if wall > 0 else np.nan
    return out.drop(columns="first").reset_index()


def _prepared(cases: pd.DataFrame) -> tuple[pd.DataFrame, bool]:
    """The case rows with phase, stamps, measured seconds and worker process."""
    df = cases.copy()
    df["timed"] = df["timed"].fillna(False).astype(bool) if "timed" in df else False
    for col in ("tier", "host", "worker"):
        df[col] = df[col].fillna("").astype(str) if col in df else ""
    df["tier"] = np.where(df["kind"].isin([Kind.WARMUP, Kind.STREAM]), "", df["tier"])
    when, estimated = stamps(df)
    df[["start", "end"]] = when
    df["task_seconds"] = _column(df, "task_seconds")
    df["task_seconds"] = df["task_seconds"].fillna(0.0)
    df["jit_seconds"] = np.nan_to_num(_column(df, "jit_seconds"))
    df["measured"] = measured_seconds(df)
    df["phase"] = [phase_of(k, t) for k, t in zip(df["kind"], df["timed"], strict=True)]
    pid = df["pid"].astype("Int64").astype(str) if "pid" in df else ""
    df["process"] = df["host"] + " " + df["worker"] + " (pid " + pid + ")"
    df.loc[df["worker"] == "", "process"] = ""  # a task that failed before it returned
    return df, estimated


def _row(part: pd.DataFrame, labels: dict[str, str], timing: set[str]) -> dict:
    ran = part[part["process"] != ""]
    busy = ran.groupby("process")["task_seconds"].sum()
    timing_busy = float(busy[busy.index.isin(timing)].sum())
    row: dict = {"cases": len(part), "wall_s": float(part["end"].max() - part["start"].min())}
    row.update({f"busy_s {label}": float(busy.get(p, 0.0)) for p, label in labels.items()})
    row["jit_s"] = float(part["jit_seconds"].sum())
    row["measured_s"] = float(part["measured"].sum())
    row["share"] = row["measured_s"] / timing_busy if timing_busy > 0 else np.nan
    return row


def timeline(cases: pd.DataFrame, report_seconds: float | None = None) -> Timeline:
    """Where the time of the run with the cases table ``cases`` went (see the module's
    docstring); ``report_seconds`` [s]: the report's writing, when known."""
    df, estimated = _prepared(cases)
    wall = float(df["end"].max() - df["start"].min()) if len(df) else np.nan
    workers = _workers(df[df["process"] != ""], wall)
    labels = dict(zip(workers["process"], workers["worker"], strict=True))
    timing = set(workers.loc[workers["timing"], "process"])
    rows = []
    order = df.assign(
        p=df["phase"].map(PHASES.index),
        k=df["kind"].map(_KIND_ORDER).fillna(9),
        t=df["tier"].map(_TIER_ORDER).fillna(-1),
    )
    for (phase, _, kind, _, tier), part in order.groupby(["p", "k", "kind", "t", "tier"]):
        what = f"{kind} {tier}".strip()
        rows.append({"phase": PHASES[int(phase)], "kind": what, **_row(part, labels, timing)})
    report = np.nan if report_seconds is None else float(report_seconds)
    rows.append({"phase": REPORT, "kind": "client", "wall_s": report})
    rows.append({"phase": ALL, "kind": "", **_row(df, labels, timing)})
    phases = pd.DataFrame(rows)
    phases["cases"] = phases["cases"].astype("Int64")
    share = float(phases["share"].iloc[-1]) if len(df) else np.nan
    return Timeline(phases, workers, wall, report, share, estimated)


def report_seconds(out: str | Path) -> float | None:
    """[s] The report's writing as stored in the run folder ``out``, or None."""
    path = Path(out) / REPORT_FILE
    try:
        value = json.loads(path.read_text()).get("report_seconds")
    except (OSError, ValueError, AttributeError):
        return None
    return float(value) if isinstance(value, int | float) else None


def store_report_seconds(out: str | Path, seconds: float) -> None:
    """Store the report's writing [s] in the run folder ``out`` (:data:`REPORT_FILE`)."""
    from rmpbench.store import write_atomic

    text = json.dumps({"report_seconds": round(float(seconds), 3)}, indent=1)
    write_atomic(Path(out) / REPORT_FILE, text.encode())


class Eta:
    """[s] What is left of a run, for its progress bar: the cases not yet finished, each at
    the mean task seconds of the finished cases of its phase and kind (before any has
    finished: of its phase; before that, its budget: ``loop_budget`` for a loop,
    ``xval_budget`` for a pass, ``stream_prior`` for a stream). The timed cases run one
    after the other on the timing worker and the untimed ones beside them on the other
    ``jobs`` − 1 workers (all on one when ``jobs`` is 1)."""

    def __init__(
        self,
        cases: list,
        jobs: int,
        loop_budget: float,
        xval_budget: float,
        stream_prior: float = 5.0,
    ) -> None:
        self.jobs = max(1, int(jobs))
        self.left: dict[tuple[str, str], int] = {}
        self.prior = {Kind.TRACK: loop_budget, Kind.XVAL: xval_budget, Kind.STREAM: stream_prior}
        self.seen: dict[tuple[str, str], tuple[float, int]] = {}  # seconds, cases
        for case in cases:
            group = self._group(case)
            self.left[group] = self.left.get(group, 0) + 1

    @staticmethod
    def _group(case: object) -> tuple[str, str]:
        kind = str(getattr(case, "kind", ""))
        timed = bool(getattr(case, "timed", False))
        return phase_of(kind, timed), f"{kind} {getattr(case, 'tier', '')}".strip()

    def done(self, case: object, task_seconds: float | None) -> None:
        """``case`` finished after ``task_seconds`` [s] of work (None: unknown)."""
        group = self._group(case)
        if self.left.get(group, 0) > 0:
            self.left[group] -= 1
        if isinstance(task_seconds, int | float) and math.isfinite(task_seconds):
            total, n = self.seen.get(group, (0.0, 0))
            self.seen[group] = (total + float(task_seconds), n + 1)

    def _mean(self, group: tuple[str, str]) -> float:
        total, n = self.seen.get(group, (0.0, 0))
        if n:
            return total / n
        same = [v for g, v in self.seen.items() if g[0] == group[0]]
        if same:
            return sum(t for t, _ in same) / sum(n for _, n in same)
        return self.prior.get(group[1].split(" ")[0], 0.0)

    def seconds(self) -> float:
        """[s] The estimate of what is left."""
        timed = untimed = 0.0
        for group, n in self.left.items():
            cost = n * self._mean(group)
            if group[0] in (LOOPS, PASSES):
                timed += cost
            else:
                untimed += cost
        if self.jobs == 1:
            return timed + untimed
        return max(timed, untimed / (self.jobs - 1))
