"""The bench's start-up study: a fresh process with an empty numba cache, then a filled one."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from typing import Any

from rmpbench.registry import available_solvers

_JIT_SNIPPET = """
import time
t0 = time.perf_counter()
import rmpbench
from rmpbench.tracking import track
t1 = time.perf_counter()
out = [t1 - t0]
for solver in {solvers!r}:
    t = time.perf_counter()
    track("four_petals", solver, preset="high", max_steps=10)
    out.append(time.perf_counter() - t)
t = time.perf_counter()
rmpbench.solve("E47", *[__import__("numpy").eye(6), [0.0] * 6, [[1.0] + [0.0] * 5], [0.1],
               [-1.0] * 6, [1.0] * 6])
out.append(time.perf_counter() - t)
print(*out)
"""


def bench_jit(solvers=("E47", "daqp-compiled")) -> dict[str, Any]:
    """Start-up in fresh processes with an empty numba cache, then with it filled: import,
    the first compiled closed loop of each solver, the first ``rmpbench.solve``."""
    solvers = [s for s in solvers if s in available_solvers()]
    out: dict[str, Any] = {"solvers": solvers}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("first_run", "cached_run"):
            t0 = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-c", _JIT_SNIPPET.format(solvers=solvers)],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            values = [float(v) for v in res.stdout.split()]
            out[label] = {
                "process_s": time.perf_counter() - t0,
                "import_s": values[0],
                "first_track_s": dict(zip(solvers, values[1:-1], strict=True)),
                "first_solve_E47_s": values[-1],
            }
    return out
