"""``rmpbench merge OUT DIR...``: runs made on several machines, combined into one folder.

No shared file system is needed: copy the run folders (or just their ``cases/``, ``steps/``,
``streams/`` and ``settings.json``) to one machine and merge them there. All of them must
have one settings fingerprint (the same scenarios, preset, repeats, solvers and package
versions); otherwise the merge is refused, naming the settings that differ, and ``OUT`` is
left untouched. ``OUT`` may be new, or a folder of the same fingerprint (merging adds to it).

Each case record is copied with its array files. Records of the same case from different
hosts are all kept (the second as ``cases/KEY@HOST.json``, its arrays with the same suffix),
so every table keeps one row per host and never pools or ranks times of two hosts; of two
records of one case from the same host, a finished one is preferred to an "error", else the
first is kept. ``OUT/merged.json`` lists the sources and their environments.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from rmpbench.store import Store, StoreError, differences, to_json, write_atomic


def _safe(host: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", host) or "unknown"


def merge_runs(out: str | Path, dirs: list[str | Path]) -> dict[str, Any]:
    """Merge the run folders ``dirs`` into ``out``; return counts (copied, kept per host,
    skipped duplicates, replaced errors).

    Raises:
        StoreError: a folder is not a run, the fingerprints differ, or ``out`` holds other
            settings or cannot be written.
    """
    out = Path(out)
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
    target = Store(out)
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
                        f"merge: {src.out}: record {row['key']} has another fingerprint"
                    )
                key, host = row["key"], row.get("host") or ""
                hosts = have.setdefault(key, {})
                if host in hosts:
                    name, status = hosts[host]
                    if status == "error" and row.get("status") != "error":
                        target.copy_case(src, row, name)
                        hosts[host] = (name, row.get("status"))
                        counts["replaced_errors"] += 1
                    else:
                        counts["duplicates"] += 1
                    continue
                name = key if not hosts else f"{key}@{_safe(host)}"
                target.copy_case(src, row, name)
                hosts[host] = (name, row.get("status"))
                counts["other_host" if name != key else "copied"] += 1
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
        write_atomic(out / "merged.json", to_json(merged, indent=2).encode())
    finally:
        target.close()
    return counts


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
