"""What a run ran on: versions of rmpbench and every solver package, Python, CPU, date, the
git commit, BLAS and numba threading, CPU flags and frequency governor."""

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


def blas() -> list[dict]:
    """The BLAS/LAPACK libraries loaded here and their thread counts (threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    keys = ("user_api", "internal_api", "version", "num_threads", "threading_layer", "architecture")
    return [{k: lib.get(k) for k in keys} for lib in threadpool_info()]


def numba_threads() -> dict:
    """numba's threading layer (once a parallel function has run) and its thread count."""
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel function has run yet in this process
        layer = f"not yet chosen (configured: {numba.config.THREADING_LAYER})"
    return {"threading_layer": layer, "threads": numba.get_num_threads()}


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def cpu_details() -> dict:
    """CPU flags (the SIMD ones), the frequency governor and the frequency, where readable."""
    flags = []
    text = _read("/proc/cpuinfo") or ""
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            flags = line.split(":", 1)[1].split()
            break
    simd = [f for f in flags if f.startswith(("sse", "avx", "fma", "neon", "asimd", "sve"))]
    return {
        "simd_flags": simd,
        "governor": _read("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor"),
        "max_freq_khz": _read("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq"),
    }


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
    """A JSON-ready description of this machine, the package versions, the git commit,
    BLAS and numba threading, and the CPU's flags and governor where readable."""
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
        "blas": blas(),
        "numba": numba_threads(),
        "cpu_details": cpu_details(),
    }
