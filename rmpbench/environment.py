"""What a run ran on: versions of rmpbench and every solver package, Python, CPU, date."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from functools import cache
from importlib import metadata
from pathlib import Path

_PACKAGES = (
    "rmpbench",
    "numpy",
    "scipy",
    "numba",
    "qpsolvers",
    "osqp",
    "clarabel",
    "proxsuite",
    "daqp",
    "quadprog",
    "piqp",
    "highspy",
    "scs",
    "cvxpy",
    "pandas",
    "matplotlib",
    "dask",
    "distributed",
    "pyarrow",
)


@cache
def cpu_model() -> str:
    """The CPU's brand string (py-cpuinfo, else /proc/cpuinfo, else platform)."""
    try:
        import cpuinfo

        return str(cpuinfo.get_cpu_info().get("brand_raw", "")) or platform.processor()
    except Exception:
        pass
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


@cache
def package_versions() -> dict[str, str | None]:
    """Installed versions of rmpbench and every package whose version can change results."""
    versions: dict[str, str | None] = {}
    for pkg in _PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return versions


@cache
def git_commit() -> str | None:
    """The git commit of the rmpbench checkout this code runs from ("+dirty" when tracked
    files have uncommitted changes), or None when it is not run from a checkout."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "") if head else None


def environment() -> dict:
    """A JSON-ready description of this machine and the package versions."""
    import socket

    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "host": socket.gethostname(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "git_commit": git_commit(),
        "packages": dict(package_versions()),
    }
