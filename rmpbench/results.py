"""A run's results tables as files: CSV for people, Parquet (pyarrow) for tools.

Every Parquet row carries where and with what it was computed: ``host``, ``cpu`` (model),
``rmpbench_version``, ``fingerprint`` (of the run's settings, see :mod:`rmpbench.store`) and
``git_commit`` (of the rmpbench checkout the client ran from; empty when not run from a
checkout). The per-QP cross-validation table (``xval_steps``) is Parquet only: one row per
QP of every stream and solver, too large for a CSV.

``results/workers.{csv,parquet}``: one row per worker process that ran cases: its host, CPU,
numba cache folder, cases run, busy seconds (wall), CPU seconds and the seconds numba spent
compiling in it (``jit_s``).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.errors import ConfigError
from rmpbench.store import Store, load_npz, write_atomic
from rmpbench.words import CaseStatus, Kind

#: Columns every Parquet row carries.
META_COLUMNS = ("host", "cpu", "rmpbench_version", "fingerprint", "git_commit")
#: Tables written as Parquet only.
PARQUET_ONLY = frozenset({"xval_steps"})


def _joined(values: pd.Series) -> str | None:
    found = sorted({str(v) for v in values.dropna()})
    return ",".join(found) if found else None


def with_metadata(table: pd.DataFrame, cases: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the :data:`META_COLUMNS` it lacks, taken from the case records: the
    CPU of the row's host, else the values of the records of the row's scenario and solver
    (joined with "," when they differ)."""
    out = table.copy()
    keys = [c for c in ("scenario", "solver") if c in out.columns and c in cases.columns]
    for col in META_COLUMNS:
        if col in out.columns:
            continue
        if col not in cases.columns or cases.empty:
            out[col] = None
            continue
        if col == "cpu" and "host" in out.columns and "host" in cases.columns:
            cpu = cases.groupby("host")["cpu"].agg(_joined)
            out[col] = out["host"].map(cpu)
        elif keys and not out.empty:
            values = cases.groupby(keys)[col].agg(_joined).rename(col).reset_index()
            out = out.merge(values, on=keys, how="left")
        else:
            out[col] = _joined(cases[col])
    for col in META_COLUMNS:
        out[col] = out[col].astype("string")
    return out


def _parquet_ready(table: pd.DataFrame) -> pd.DataFrame:
    """Object columns of mixed types (e.g. numbers and None) as strings, so that pyarrow
    can type every column."""
    out = table.copy()
    for col in out.columns:
        if out[col].dtype == object:
            kinds = {type(v) for v in out[col].dropna()}
            if len(kinds) > 1 or (kinds and not kinds <= {str, bool}):
                out[col] = out[col].map(lambda v: None if _missing(v) else str(v))
    return out


def _missing(v: object) -> bool:
    return v is None or (isinstance(v, float) and np.isnan(v))


def _csv_bytes(table: pd.DataFrame) -> bytes:
    return table.to_csv(index=False).encode()


def _parquet_bytes(table: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    _parquet_ready(table).to_parquet(buf, index=False, engine="pyarrow")
    return buf.getvalue()


def xval_steps_table(out: str | Path) -> pd.DataFrame:
    """One row per QP of every cross-validation case: scenario, solver, tier, point (the
    case's grid point, "" for the run's own settings), host, then the case's per-QP arrays
    (k, status, passed, x_error, …)."""
    frames = []
    for row in Store(out).records():
        if row.get("kind") != Kind.XVAL or row.get("status") == CaseStatus.ERROR:
            continue
        for rel in row.get("files", []):
            arrays = load_npz(Path(out) / rel)
            if arrays is None:
                continue
            frame = pd.DataFrame(arrays)
            for pos, col in enumerate(("scenario", "solver", "tier", "point", "host")):
                value = (row.get(col) or "") if col == "point" else row.get(col)
                frame.insert(pos, col, value)
            frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def workers_table(cases: pd.DataFrame) -> pd.DataFrame:
    """Per worker process: host, CPU, numba cache folder, cases, busy and JIT seconds."""
    need = {"worker", "host", "jit_seconds"}
    if cases.empty or not need <= set(cases.columns):
        return pd.DataFrame()
    df = cases.dropna(subset=["worker"]).copy()
    if "pid" in df:
        df["process"] = (
            df["worker"].astype(str) + " (pid " + df["pid"].astype("Int64").astype(str) + ")"
        )
    else:
        df["process"] = df["worker"].astype(str)
    g = df.groupby(["host", "process"], sort=True)
    out = pd.DataFrame(
        {
            "cpu": g["cpu"].first() if "cpu" in df else None,
            "numba_cache_dir": g["numba_cache_dir"].first() if "numba_cache_dir" in df else None,
            "cases": g.size(),
            "timed_cases": g["timed"].agg(lambda t: int(np.sum(t.fillna(False).astype(bool))))
            if "timed" in df
            else None,
            "busy_s": g["task_seconds"].sum() if "task_seconds" in df else np.nan,
            "cpu_s": g["cpu_seconds"].sum() if "cpu_seconds" in df else np.nan,
            "jit_s": g["jit_seconds"].sum(),
        }
    ).reset_index()
    return out.rename(columns={"process": "worker"})


def write_results(out: Path, tables: dict[str, pd.DataFrame]) -> None:
    """Write every table of ``tables`` as results/NAME.csv (not those in
    :data:`PARQUET_ONLY`) and results/NAME.parquet with the per-row metadata columns, plus
    the workers table (JIT time per worker); atomically, file by file."""
    out = Path(out)
    folder = out / "results"
    folder.mkdir(parents=True, exist_ok=True)
    cases = tables.get("cases")
    if cases is None:
        cases = pd.DataFrame(Store(out).records())
    tables = dict(tables)
    tables.setdefault("workers", workers_table(cases))
    for name, table in tables.items():
        if name not in PARQUET_ONLY:
            write_atomic(folder / f"{name}.csv", _csv_bytes(table))
        write_atomic(folder / f"{name}.parquet", _parquet_bytes(with_metadata(table, cases)))
    for name in PARQUET_ONLY:
        stale = folder / f"{name}.csv"  # the CSV of older versions
        if stale.is_file():
            stale.unlink()


def read_table(out: str | Path, name: str) -> pd.DataFrame:
    """results/NAME.parquet of a run folder, else results/NAME.csv, else an empty frame."""
    folder = Path(out) / "results"
    if (folder / f"{name}.parquet").is_file():
        return pd.read_parquet(folder / f"{name}.parquet")
    if (folder / f"{name}.csv").is_file():
        return pd.read_csv(folder / f"{name}.csv")
    return pd.DataFrame()


@dataclass
class Results:
    """A run folder's results, as :func:`load` returns them.

    Attributes:
        folder: the run folder.
        config: its config.json (what was run); environment: its environment.json.
        tables: name → DataFrame: ``cases`` (one row per stored record), ``timing``,
            ``tracking``, ``drift``, ``xval``, ``streams``, ``latency`` (per-step latency of
            every tier); rows at a grid point carry it in ``point`` ("" for the run's own).
    """

    folder: Path
    config: dict
    environment: dict
    tables: dict[str, pd.DataFrame]

    def __getitem__(self, name: str) -> pd.DataFrame:
        return self.tables[name]

    @property
    def scenarios(self) -> list[str]:
        return list(dict.fromkeys(self.config.get("scenarios", [])))

    @property
    def tracked(self) -> list[str]:
        """The solvers of the run's own closed loops."""
        return list(self.config.get("track_solvers", []))


def tables_of(df: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The tables of a run made from its case rows (:func:`case_rows`): cases, timing,
    tracking, drift, xval, streams, latency."""
    from rmpbench.tables import (
        drift_table,
        solver_internal_latency,
        stream_table,
        timing_table,
        tracking_table,
        xval_table,
    )

    tracking = tracking_table(df)
    return {
        "cases": df.drop(columns=[c for c in ("traceback",) if c in df.columns]),
        "timing": timing_table(df),
        "tracking": tracking,
        "drift": drift_table(df),
        "xval": xval_table(df),
        "streams": stream_table(df),
        "latency": pd.concat([tracking, solver_internal_latency(df)], ignore_index=True),
    }


def case_rows(folder: str | Path) -> pd.DataFrame:
    """The folder's case records, else its results/cases table (a committed run keeps its
    tables, not its cases/ folder).

    Raises:
        ConfigError: (a ValueError) the folder holds neither a readable case record nor a
            cases table: not a run folder.
    """
    from rmpbench.tables import cases_frame

    folder = Path(folder)
    rows = Store(folder).records()
    if rows:
        return cases_frame(rows)
    table = read_table(folder, "cases")
    if table.empty or "kind" not in table.columns:
        raise ConfigError(
            f"{folder}: no finished cases: no readable case record under {folder}/cases and "
            f"no table {folder}/results/cases.parquet (or .csv); is it a run folder?"
        )
    return table


def load(folder: str | Path) -> Results:
    """Read a run (or sweep) folder's stored cases into tables: the way to read results in
    a notebook (``rmpbench.results.load("reports/reference")["xval"]``). The cases are its
    records (``cases/*.json``), else, for a folder without them (a committed run), its table
    results/cases, from which the same tables follow.

    Raises:
        ConfigError: (a ValueError) the folder holds neither a readable case record nor a
            cases table: not a run folder.
    """
    import json

    folder = Path(folder)
    tables = tables_of(case_rows(folder))

    def read(name: str) -> dict:
        path = folder / name
        return json.loads(path.read_text()) if path.is_file() else {}

    return Results(folder, read("config.json"), read("environment.json"), tables)
