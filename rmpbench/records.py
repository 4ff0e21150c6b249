"""What a case record (``cases/KEY.json`` of a run folder) must hold to be read.

A record is a JSON object with a non-empty string ``key`` and ``kind``; the fields rmpbench
writes have the types below (a record holding ``"status": 5`` or ``"success_rate": "high"``
was not written by rmpbench, or was damaged); its status is a
:class:`rmpbench.words.CaseStatus`; its ``files`` are relative paths inside the run folder.
:func:`record_problem` says what is wrong with one; the store treats such a record as
unreadable (a warning naming the file, and ``--resume`` runs the case again).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.words import CaseStatus

#: The types of the fields of a case record that rmpbench writes; a record whose field holds
#: another type (``"status": 5``, ``"success_rate": "high"``) is unreadable. Fields not named
#: here are not checked; None (JSON null) is admitted wherever a value may be missing.
_TEXT_FIELDS = frozenset(
    {
        "key",
        "kind",
        "scenario",
        "solver",
        "tier",
        "status",
        "message",
        "fingerprint",
        "host",
        "cpu",
        "worker",
        "record",
        "rmpbench_version",
        "git_commit",
        "finished",
        "numba_cache_dir",
        "traceback",
        "clock",
    }
)
_INTEGER_FIELDS = frozenset(
    {
        "repeat",
        "pid",
        "cores",
        "steps",
        "problems",
        "failed_steps",
        "inaccurate_steps",
        "iterations_max",
    }
)
_NUMBER_FIELDS = frozenset(
    {
        "drift_norm",
        "max_position_error",
        "final_position_error",
        "joint_limit_violation",
        "velocity_limit_violation",
        "iterations_mean",
        "total_time",
        "tau",
        "success_rate",
        "solved_rate",
        "x_error_median",
        "x_error_worst",
        "objective_gap_worst",
        "violation_worst",
        "time_median",
        "internal_median",
        "kkt_worst",
        "time_sgm",
        "internal_sgm",
        "success_tol",
        "active_fraction",
        "seconds",
        "elapsed",
        "jit_seconds",
        "task_seconds",
        "cpu_seconds",
        "us_per_step",
        "started_at",
        "ended_at",
        "measured_seconds",
    }
)
#: Families of number fields, by prefix (drift_1 …, latency_p50 …, internal_total …).
_NUMBER_PREFIXES = ("drift_", "latency_", "internal_")
_FLAG_FIELDS = frozenset({"timed"})
_STATUSES = frozenset(s.value for s in CaseStatus)


def _is_number(value: Any) -> bool:
    return value is None or (isinstance(value, int | float) and not isinstance(value, bool))


def _field_problem(name: str, value: Any) -> str | None:
    """Why ``value`` cannot be the record field ``name``, or None."""
    if name in _TEXT_FIELDS:
        ok = value is None or isinstance(value, str)
        kind = "a string"
    elif name in _INTEGER_FIELDS:
        ok = value is None or (isinstance(value, int) and not isinstance(value, bool))
        ok = ok or (isinstance(value, float) and not np.isfinite(value))  # NaN: unknown
        kind = "an integer"
    elif name in _NUMBER_FIELDS or name.startswith(_NUMBER_PREFIXES):
        ok, kind = _is_number(value), "a number"
    elif name in _FLAG_FIELDS:
        ok, kind = value is None or isinstance(value, bool), "true or false"
    else:
        return None
    return None if ok else f"field {name!r} must be {kind}, got {value!r}"


def record_problem(row: Any) -> str | None:
    """Why ``row`` (a parsed case record) cannot be used, or None: not a dict, no key or
    kind, a field of the wrong type, a status that is no case status, or array files that
    are not relative paths inside the run folder."""
    if not isinstance(row, dict) or "key" not in row or "kind" not in row:
        return "not a case record"
    for name in ("key", "kind"):
        if not isinstance(row[name], str) or not row[name]:
            return f"field {name!r} must be a non-empty string, got {row[name]!r}"
    for name, value in row.items():
        problem = _field_problem(name, value)
        if problem is not None:
            return problem
    if "status" in row and row["status"] not in _STATUSES:
        return (
            f"field 'status' must be one of {', '.join(sorted(_STATUSES))}, got {row['status']!r}"
        )
    files = row.get("files", [])
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return f"field 'files' must be a list of paths, got {files!r}"
    for rel in files:
        path = Path(rel)
        if path.is_absolute() or ".." in path.parts or not path.parts:
            return f"field 'files' names {rel!r}, not a path inside the run folder"
    return None
