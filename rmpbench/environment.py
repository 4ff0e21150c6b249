"""What a run ran on: versions of rmpbench and every solver package, Python, CPU, date."""

from __future__ import annotations

import os
import platform
from datetime import UTC, datetime
from importlib import metadata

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
)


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


def environment() -> dict:
    """A JSON-ready description of this machine and the package versions."""
    versions = {}
    for pkg in _PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "packages": versions,
    }
