"""The results store of a run folder: case records, per-step arrays and the settings fingerprint.

Layout of a run folder ``OUT``::

    settings.json        the settings fingerprint: every value that determines the results
    config.json          the run's configuration (for people and the report)
    environment.json     versions, CPU, date of the client that started the run
    cases/KEY.json       one record per finished case (it names its array files)
    steps/*.npz          per-step arrays of closed loops and cross-validation
    streams/NAME.npz     the subproblem stream of each scenario with its verified optima
    results/, figures/   built from the records by the report

Rules:

- Only the client writes the store (workers return their results): no shared file system.
- Every write is atomic: to ``.tmp-<random>.partial`` in the target folder (a name that never
  matches ``*.json`` or ``*.npz``), then ``os.replace``. A record is written after its arrays,
  so a record on disk means its arrays are complete. Leftover temporary files are removed
  when a run opens the folder.
- A record that cannot be read (truncated, not JSON, a field of the wrong type, arrays
  missing or truncated) is treated as missing, with a warning naming the file: ``--resume``
  runs it again. It is never a crash.
- A record with status "error" is not finished: ``--resume`` runs it again.
- Every record carries the settings fingerprint. A folder never holds records of two
  fingerprints: opening it with other settings raises :class:`StoreError` naming the settings
  that differ, and leaves the folder untouched.
- One process at a time: a run holds an exclusive lock on ``OUT/.lock`` (POSIX systems).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import os
import uuid
import warnings
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.errors import RmpbenchError
from rmpbench.records import record_problem
from rmpbench.words import CaseStatus

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no folder lock
    fcntl = None  # type: ignore[assignment]

#: Sub-folders of a run folder.
FOLDERS = ("cases", "steps", "streams", "results", "figures")
SETTINGS_FILE = "settings.json"
_TMP_PREFIX = ".tmp-"
_TMP_SUFFIX = ".partial"


class StoreError(RmpbenchError):
    """The folder cannot hold this run (mixed settings, unwritable, in use): exit status 2."""


class StoreWarning(UserWarning):
    """A file of the store that cannot be read; it is treated as missing."""


def fingerprint(settings: dict[str, Any]) -> str:
    """The settings' fingerprint: SHA-256 (first 16 hex digits) of their canonical JSON."""
    text = json.dumps(settings, sort_keys=True, default=_json_default, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def differences(stored: dict[str, Any], current: dict[str, Any], limit: int = 12) -> list[str]:
    """One line per setting that differs between two settings dicts ("name: A there, B here")."""
    lines = []
    for key in sorted(set(stored) | set(current)):
        a, b = stored.get(key, "<not set>"), current.get(key, "<not set>")
        if _canonical(a) != _canonical(b):
            lines.append(f"{key}: {a!r} there, {b!r} here")
    if len(lines) > limit:
        lines = [*lines[:limit], f"... and {len(lines) - limit} more"]
    return lines


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=_json_default)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def to_json(value: Any, **kw: Any) -> str:
    """JSON text of ``value`` (numpy scalars and arrays allowed)."""
    return json.dumps(value, default=_json_default, **kw)


def _fail(action: str, path: Path, exc: OSError) -> StoreError:
    hint = {
        errno.ENOSPC: "the disk is full",
        errno.EDQUOT: "the disk quota is exhausted",
        errno.EROFS: "the file system is read-only",
        errno.EACCES: "permission denied",
        errno.EPERM: "permission denied",
    }.get(exc.errno or 0, exc.strerror or str(exc))
    return StoreError(f"cannot {action} {path}: {hint} ({type(exc).__name__}: {exc})")


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary name, fsync, rename).

    Raises:
        StoreError: the folder is read-only, full, or otherwise unwritable.
    """
    tmp = path.parent / f"{_TMP_PREFIX}{uuid.uuid4().hex}{_TMP_SUFFIX}"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _fail("write", path, exc) from None


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed .npz file of ``arrays`` as bytes."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def npz_readable(path: Path) -> str | None:
    """None when ``path`` is a complete .npz file, else why not (missing, truncated, …).

    Reads the zip directory at the end of the file (a truncated file has none) and checks
    that every member is a .npy entry; it does not decompress the data.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except FileNotFoundError:
        return "missing"
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        return f"unreadable ({type(exc).__name__}: {exc})"
    if not names or not all(n.endswith(".npy") for n in names):
        return "not an .npz file"
    return None


def load_npz(path: Path) -> dict[str, np.ndarray] | None:
    """Every array of an .npz file, or None (with a StoreWarning) when it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        return None
    except Exception as exc:
        warnings.warn(
            f"{path}: unreadable ({type(exc).__name__}: {exc}); treated as missing",
            StoreWarning,
            stacklevel=2,
        )
        return None


class Store:
    """The results store of the run folder ``out`` (see the module docstring)."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self._lock: int | None = None

    # ----------------------------------------------------------------------------- reading

    @property
    def settings_path(self) -> Path:
        return self.out / SETTINGS_FILE

    def stored_settings(self) -> dict[str, Any] | None:
        """The settings and fingerprint recorded in the folder ({"fingerprint", "settings"}),
        or None when there are none (a new folder, or one written by an older rmpbench)."""
        try:
            raw = json.loads(self.settings_path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise StoreError(
                f"{self.settings_path}: unreadable ({type(exc).__name__}: {exc}); this folder's "
                "settings are unknown, so its results cannot be continued; use a new --out"
            ) from None
        if not isinstance(raw, dict) or "fingerprint" not in raw or "settings" not in raw:
            raise StoreError(f"{self.settings_path}: not a settings file of rmpbench")
        return raw

    def _record_paths(self) -> Iterator[Path]:
        folder = self.out / "cases"
        if folder.is_dir():
            yield from sorted(folder.glob("*.json"))

    def _read_record(self, path: Path, *, check_files: bool) -> dict | None:
        try:
            row = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            why = f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"{path}: unreadable case record ({why}); treated as missing",
                StoreWarning,
                stacklevel=3,
            )
            return None
        problem = record_problem(row)
        if problem is not None:
            warnings.warn(
                f"{path}: unreadable case record ({problem}); treated as missing",
                StoreWarning,
                stacklevel=3,
            )
            return None
        if check_files:
            for rel in row.get("files", []):
                why = npz_readable(self.out / rel)
                if why is not None:
                    warnings.warn(
                        f"{self.out / rel}: {why} (arrays of case {row['key']}); the case is "
                        "treated as missing",
                        StoreWarning,
                        stacklevel=3,
                    )
                    return None
        return row

    def records(self, *, check_files: bool = True) -> list[dict]:
        """Every readable case record (sorted by file name); unreadable ones are skipped
        with a :class:`StoreWarning` naming the file."""
        out = []
        for path in self._record_paths():
            row = self._read_record(path, check_files=check_files)
            if row is not None:
                out.append(row)
        return out

    def fingerprints(self) -> set[str | None]:
        """The fingerprints of the readable records (None for a record without one)."""
        return {r.get("fingerprint") for r in self.records(check_files=False)}

    def done_keys(self, fp: str | None = None) -> set[str]:
        """Keys of the finished cases: readable, complete (their arrays readable), of
        fingerprint ``fp`` (when given) and not ended in "error"."""
        return {
            r["key"]
            for r in self.records()
            if r.get("status") != CaseStatus.ERROR and (fp is None or r.get("fingerprint") == fp)
        }

    def load_stream(self, name: str) -> dict[str, np.ndarray] | None:
        """The stored stream arrays of scenario ``name``, or None."""
        return load_npz(self.out / "streams" / f"{name}.npz")

    def has_results(self) -> bool:
        """True when the folder holds any case record (readable or not)."""
        return any(True for _ in self._record_paths())

    # ------------------------------------------------------------------------------ opening

    def check(self, settings: dict[str, Any]) -> str:
        """The fingerprint of ``settings``, after checking that the folder holds no results
        of another fingerprint. Reads only; writes nothing.

        Raises:
            StoreError: the folder holds results of other settings (the message names the
                settings that differ) or results without a fingerprint.
        """
        fp = fingerprint(settings)
        stored = self.stored_settings()
        # a settings.json with no record beside it (a run that never ran a case, e.g. its
        # scheduler unreachable) holds no results: it is replaced, not a reason to refuse
        if stored is not None and stored["fingerprint"] != fp and self.has_results():
            lines = differences(stored["settings"], settings)
            raise StoreError(
                f"{self.out} holds results of other settings (fingerprint "
                f"{stored['fingerprint']} there, {fp} here); they differ in:\n  "
                + "\n  ".join(lines or ["(the same values, a different fingerprint format)"])
                + "\nnothing was changed; use a new --out for these settings"
            )
        found = self.fingerprints() - {fp}
        if found:
            which = ", ".join(sorted(str(f) for f in found))
            old = "; records without one were written by an older rmpbench" if None in found else ""
            raise StoreError(
                f"{self.out} holds case records of other settings (fingerprints {which}; "
                f"this run: {fp}){old}; nothing was changed; use a new --out"
            )
        return fp

    def open(
        self,
        settings: dict[str, Any],
        *,
        config: dict[str, Any] | None = None,
        environment: dict[str, Any] | None = None,
        keep_environment: bool = False,
    ) -> str:
        """Check the settings (:meth:`check`), lock the folder, remove leftover temporary
        files and write settings.json, config.json and environment.json; return the
        fingerprint. ``keep_environment`` keeps an existing environment.json (a resume).

        Raises:
            StoreError: mixed settings, an unwritable or full folder, or a folder in use.
        """
        fp = self.check(settings)
        try:
            for sub in FOLDERS:
                (self.out / sub).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _fail("create", self.out, exc) from None
        self._acquire()
        try:
            fp = self.check(settings)  # again, under the lock
            self.clean_temporary()
            write_atomic(
                self.settings_path,
                to_json({"fingerprint": fp, "settings": settings}, indent=1).encode(),
            )
            if config is not None:
                write_atomic(self.out / "config.json", to_json(config, indent=2).encode())
            env = self.out / "environment.json"
            if environment is not None and not (keep_environment and env.is_file()):
                write_atomic(env, to_json(environment, indent=2).encode())
        except BaseException:
            self.close()
            raise
        return fp

    def lock(self) -> None:
        """Hold the folder's exclusive lock (as :meth:`open` does) until :meth:`close`.

        Raises:
            StoreError: the folder is in use by another rmpbench process, or unwritable.
        """
        self._acquire()

    def _acquire(self) -> None:
        if fcntl is None:
            return
        path = self.out / ".lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise _fail("write", path, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise StoreError(
                f"{self.out} is in use by another rmpbench process (locked: {path})"
            ) from None
        self._lock = fd

    def close(self) -> None:
        """Release the folder's lock."""
        if self._lock is not None and fcntl is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock, fcntl.LOCK_UN)
                os.close(self._lock)
            self._lock = None

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def clean_temporary(self) -> list[Path]:
        """Remove leftover temporary files (of this and of older rmpbench versions)."""
        removed = []
        for sub in ("", *FOLDERS):
            folder = self.out / sub
            if not folder.is_dir():
                continue
            for path in folder.iterdir():
                name = path.name
                legacy = ".tmp" in name and name.split(".tmp", 1)[1][:1].isdigit()
                if (name.startswith(_TMP_PREFIX) and name.endswith(_TMP_SUFFIX)) or legacy:
                    try:
                        path.unlink()
                    except OSError as exc:
                        raise _fail("remove", path, exc) from None
                    removed.append(path)
        return removed

    # ------------------------------------------------------------------------------ writing

    def write_case(
        self, row: dict[str, Any], files: dict[str, dict[str, np.ndarray]] | None = None
    ) -> None:
        """Store one finished case: its arrays first (``files``: path relative to the folder →
        arrays), then its record ``cases/<key>.json`` naming them.

        Raises:
            StoreError: the folder is unwritable or full.
        """
        files = files or {}
        for rel, arrays in files.items():
            write_atomic(self.out / rel, npz_bytes(arrays))
        row = dict(row, files=sorted(files))
        write_atomic(self.out / "cases" / f"{row['key']}.json", to_json(row).encode())

    def copy_case(self, source: Store, row: dict[str, Any], name: str | None = None) -> None:
        """Copy the record ``row`` of ``source`` and its array files into this store, under
        the record name ``name`` (default: its key); a renamed record's files get the same
        suffix."""
        name = name or row["key"]
        suffix = name[len(row["key"]) :]
        files = []
        for rel in row.get("files", []):
            target = rel if not suffix else rel.removesuffix(".npz") + suffix + ".npz"
            try:
                data = (source.out / rel).read_bytes()
            except OSError as exc:
                raise StoreError(f"cannot read {source.out / rel}: {exc}") from None
            write_atomic(self.out / target, data)
            files.append(target)
        new = dict(row, files=files)
        if suffix:
            new["record"] = name
        write_atomic(self.out / "cases" / f"{name}.json", to_json(new).encode())

    def copy_file(self, source: Store, rel: str) -> None:
        """Copy one file (path relative to the folders) from ``source`` atomically."""
        try:
            data = (source.out / rel).read_bytes()
        except OSError as exc:
            raise StoreError(f"cannot read {source.out / rel}: {exc}") from None
        write_atomic(self.out / rel, data)
