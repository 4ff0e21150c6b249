"""The bench's start-up study: a fresh process with an empty numba cache, then a filled one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

from rmpbench.registry import available_solvers, get_solver
from rmpbench.words import Family

_JIT_SNIPPET = """
import json, time
t0 = time.perf_counter()
import rmpbench
from rmpbench.tracking import track
out = {{"import_s": time.perf_counter() - t0, "first_track_s": {{}}, "first_track_cpu_s": {{}}}}
for solver in {solvers!r}:
    t, c = time.perf_counter(), time.process_time()
    track("four_petals", solver, preset="high", max_steps=10)
    out["first_track_s"][solver] = time.perf_counter() - t
    out["first_track_cpu_s"][solver] = time.process_time() - c
t = time.perf_counter()
rmpbench.solve("E47", *[__import__("numpy").eye(6), [0.0] * 6, [[1.0] + [0.0] * 5], [0.1],
               [-1.0] * 6, [1.0] * 6])
out["first_solve_E47_s"] = time.perf_counter() - t
print(json.dumps(out))
"""


def bench_jit(solvers=("E47", "daqp-compiled")) -> dict[str, Any]:
    """Start-up in fresh processes with an empty numba cache, then with it filled: import,
    the first compiled closed loop of each solver in turn (wall and CPU seconds: the cold
    compile of its loop, issue #27), the first ``rmpbench.solve``."""
    # a fresh process has the package's solvers and its plug-ins, not a C library named on
    # this process's command line
    here = [s for s in solvers if s in available_solvers()]
    solvers = [s for s in here if get_solver(s).family != Family.C_ABI]
    skipped = [s for s in here if s not in solvers]
    out: dict[str, Any] = {"solvers": solvers, "not_measured": skipped}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("first_run", "cached_run"):
            t0 = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-c", _JIT_SNIPPET.format(solvers=solvers)],
                env=env,
                capture_output=True,
                text=True,
            )
            out[label] = {"process_s": time.perf_counter() - t0}
            if res.returncode != 0:  # the study's failure is a row of the bench, not its end
                tail = (res.stderr.strip().splitlines() or ["no message"])[-1]
                out[label]["error"] = f"exit status {res.returncode}: {tail}"
                continue
            out[label].update(json.loads(res.stdout.strip().splitlines()[-1]))
    return out
