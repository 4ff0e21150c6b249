"""``rmpbench merge OUT DIR...``: runs made on several machines, combined into one folder.

No shared file system is needed: copy the run folders (or just their ``cases/``, ``steps/``,
``streams/`` and ``settings.json``) to one machine and merge them there. All of them must
have one settings fingerprint (the same scenarios, preset, repeats, solvers and package
versions); otherwise the merge is refused, naming the settings that differ. ``OUT`` may be
new, or a folder of the same fingerprint (merging adds to it).

The merge is written into a temporary folder beside ``OUT`` (``.OUT.merge-<random>.partial``,
holding a copy of ``OUT`` when it exists) and renamed to ``OUT`` only when it is complete, so
a merge refused half-way (a record of another fingerprint, an unreadable array file, a full
disk) leaves ``OUT`` as it was, or absent, and no partial folder behind.

Each case record is copied with its array files. Records of the same case from different
hosts are all kept (the second as ``cases/KEY@HOST.json``, its arrays with the same suffix),
so every table keeps one row per host and never pools or ranks times of two hosts; of two
records of one case from the same host, a finished one is preferred to an "error", else the
first is kept. ``OUT/merged.json`` lists the sources and their environments.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import uuid
from pathlib import Path
from typing import Any

from rmpbench.store import Store, StoreError, differences, to_json, write_atomic
from rmpbench.words import CaseStatus


def _safe(host: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", host) or "unknown"


def merge_runs(out: str | Path, dirs: list[str | Path]) -> dict[str, Any]:
    """Merge the run folders ``dirs`` into ``out``; return counts (copied, kept per host,
    skipped duplicates, replaced errors). ``out`` changes only when the merge is complete.

    Raises:
        StoreError: a folder is not a run, the fingerprints differ (in the folders or in
            one of their records), or ``out`` holds other settings, is in use or cannot
            be written; ``out`` is then left as it was.
    """
    out = Path(out)
    sources, first = _checked_sources(out, dirs)
    current = Store(out)
    if out.exists():
        if not out.is_dir():
            raise StoreError(f"merge: {out} exists and is not a folder")
        current.check(first["settings"])  # reads only: OTHER settings are refused here
        current.lock()
    staging = out.parent / f".{out.name}.merge-{uuid.uuid4().hex}.partial"
    new_parent = not out.parent.exists()
    try:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            if out.exists():
                shutil.copytree(out, staging, ignore=shutil.ignore_patterns(".lock", ".tmp-*"))
        except OSError as exc:
            raise StoreError(f"merge: cannot write beside {out}: {exc}") from None
        counts = _merge_into(staging, sources, first)
        _swap(staging, out)
    except BaseException:
        if new_parent:
            shutil.rmtree(out.parent, ignore_errors=True)
        raise
    finally:
        current.close()
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return counts


def _checked_sources(out: Path, dirs: list[str | Path]) -> tuple[list[Store], dict]:
    """The stores of ``dirs`` and the first one's settings, after checking that each is a
    run folder (not ``out`` itself) and that all have one fingerprint."""
    sources = [Store(d) for d in dirs]
    if not sources:
        raise StoreError("merge: name at least one run folder to merge")
    stored = []
    for src in sources:
        if src.out.resolve() == out.resolve():
            raise StoreError(f"merge: {src.out} is the output folder itself")
        s = src.stored_settings()
        if s is None:
            raise StoreError(
                f"merge: {src.out} has no settings.json (not a run folder of this rmpbench)"
            )
        stored.append(s)
    first = stored[0]
    for src, s in zip(sources[1:], stored[1:], strict=True):
        if s["fingerprint"] != first["fingerprint"]:
            lines = differences(first["settings"], s["settings"])
            raise StoreError(
                f"merge: {src.out} has other settings than {sources[0].out} (fingerprint "
                f"{s['fingerprint']} vs {first['fingerprint']}); they differ in:\n  "
                + "\n  ".join(lines)
                + f"\nnothing was changed in {out}"
            )
    return sources, first


def _merge_into(target_dir: Path, sources: list[Store], first: dict) -> dict[str, int]:
    """Copy the records of ``sources`` (one fingerprint, ``first``'s) into the run folder
    ``target_dir`` (new, or a copy of the output folder); the counts."""
    target = Store(target_dir)
    config = _read_json(sources[0].out / "config.json")
    env = _read_json(sources[0].out / "environment.json")
    fp = target.open(first["settings"], config=config, environment=env, keep_environment=True)
    counts = {"copied": 0, "other_host": 0, "duplicates": 0, "replaced_errors": 0}
    try:
        have: dict[str, dict[str, tuple[str, str | None]]] = {}  # key -> host -> (name, status)
        for row in target.records(check_files=False):
            name = row.get("record", row["key"])
            have.setdefault(row["key"], {})[row.get("host") or ""] = (name, row.get("status"))
        for src in sources:
            for row in src.records():
                if row.get("fingerprint") != fp:
                    raise StoreError(
                        f"merge: {src.out}: record {row['key']} has another fingerprint "
                        f"({row.get('fingerprint')}, the runs' is {fp}); nothing was merged"
                    )
                _copy_record(target, src, row, have.setdefault(row["key"], {}), counts)
        merged = {
            "fingerprint": fp,
            "sources": [
                {
                    "path": str(src.out.resolve()),
                    "environment": _read_json(src.out / "environment.json"),
                }
                for src in sources
            ],
            "counts": counts,
        }
        write_atomic(target_dir / "merged.json", to_json(merged, indent=2).encode())
    finally:
        target.close()
    return counts


def _copy_record(
    target: Store,
    src: Store,
    row: dict,
    hosts: dict[str, tuple[str, str | None]],
    counts: dict[str, int],
) -> None:
    """Copy one record of ``src`` unless ``hosts`` (its case's records in ``target``, by
    host) has it already; a finished record replaces an "error" of the same host."""
    key, host = row["key"], row.get("host") or ""
    if host in hosts:
        name, status = hosts[host]
        if status == CaseStatus.ERROR and row.get("status") != CaseStatus.ERROR:
            target.copy_case(src, row, name)
            hosts[host] = (name, row.get("status"))
            counts["replaced_errors"] += 1
        else:
            counts["duplicates"] += 1
        return
    name = key if not hosts else f"{key}@{_safe(host)}"
    target.copy_case(src, row, name)
    hosts[host] = (name, row.get("status"))
    counts["other_host" if name != key else "copied"] += 1


def _swap(staging: Path, out: Path) -> None:
    """Put the complete merge ``staging`` in the place of ``out`` (renames in one folder)."""
    old = out.parent / f".{out.name}.old-{uuid.uuid4().hex}.partial"
    try:
        if out.exists():
            os.rename(out, old)
        os.rename(staging, out)
    except OSError as exc:
        if old.exists() and not out.exists():
            with contextlib.suppress(OSError):
                os.rename(old, out)
        raise StoreError(f"merge: cannot put the merged folder in place of {out}: {exc}") from None
    shutil.rmtree(old, ignore_errors=True)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
