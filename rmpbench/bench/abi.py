"""The C ABI's cost in the bench: a null C solver against the null numba kernel, and the
example C solver (examples/c_solver/, a C port of dual-newton) against dual-newton, all on
one stream in one process.

The null C solver (``rmpbench/c_abi/null_solver.c``: x = lb, y = 0, SOLVED) and the
example are built here with the system C compiler (``cc``, else ``gcc``) into a temporary
folder; without one, or without the example's source (an installed rmpbench has no
examples/), the result says so instead of a figure. Each solver runs the compiled stream
pass (warm, no clock per QP) over the same QPs; its ns per QP is the pass's wall time over
the QPs, the minimum over interleaved repeats (a busy machine only adds time). Each row
runs over its own copy of the stream's arrays, made before the first pass: the C ABI hands
a library the arrays themselves (:mod:`rmpbench.c_abi.kernel`), and a library that writes
into them changes only its own row's QPs.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import rmpbench
from rmpbench.c_abi import c_solver, header_path
from rmpbench.compiled.kernels import null_state
from rmpbench.compiled.loop import solve_sequence
from rmpbench.presets import load_preset
from rmpbench.registry import get_solver
from rmpbench.stream import SubproblemStream

NULL_SOURCE = Path(__file__).resolve().parents[1] / "c_abi" / "null_solver.c"
_CHECKOUT = Path(rmpbench.__file__).resolve().parents[1]
EXAMPLE_SOURCE = _CHECKOUT / "examples" / "c_solver" / "dual_newton.c"
#: The rows of the comparison: (label, what it is).
ROWS = {
    "null C": "rmpbench/c_abi/null_solver.c through the C ABI",
    "null numba": "the null numba kernel (rmpbench.compiled.kernels.null_kernel)",
    "example C": "examples/c_solver/dual_newton.c through the C ABI",
    "dual-newton": "dual-newton (numba)",
}


def compiler() -> str | None:
    """The system C compiler: ``cc`` on PATH, else ``gcc``, else None."""
    return shutil.which("cc") or shutil.which("gcc")


def build(cc: str, source: Path, out: Path) -> Path:
    """``source`` as a shared library ``out`` against the packaged header (-O2)."""
    cmd = [cc, "-O2", "-std=c11", "-fPIC", "-shared", "-D_POSIX_C_SOURCE=199309L"]
    cmd += [f"-I{header_path().parent}", "-o", str(out), str(source), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


def _pass(state, arrays, out) -> float:
    """ns per QP of one untimed warm compiled pass of ``state`` over ``arrays``."""
    U, status, iterations, step_ns, internal = out
    start = time.perf_counter_ns()
    solve_sequence(state, *arrays, U, status, iterations, step_ns, internal, True, 0)
    return (time.perf_counter_ns() - start) / status.shape[0]


def _pass_output(K: int, n: int, m: int) -> tuple[np.ndarray, ...]:
    """The arrays a pass over K QPs writes: U, status, iterations, step_ns, internal."""
    return (
        np.zeros((K, n + m)),
        np.zeros(K, np.int64),
        np.zeros(K, np.int64),
        np.zeros(K, np.int64),
        np.zeros(K),
    )


def _states(folder: Path, cc: str, n: int, m: int) -> tuple[dict, str]:
    """label → state of each solver that could be built, and a note on those that could not."""
    spec = load_preset("high")
    null_c = c_solver("null-c", build(cc, NULL_SOURCE, folder / "libnull.so"), "rmpbench_null")
    states = {"null C": null_c.state(n, m, {}), "null numba": null_state()}
    note = ""
    if EXAMPLE_SOURCE.is_file():
        lib = build(cc, EXAMPLE_SOURCE, folder / "libdual_newton.so")
        example = c_solver("dual-newton-c-bench", lib, "dual_newton")
        states["example C"] = example.state(n, m, {})
    else:
        note = f"the example C solver's source is not here ({EXAMPLE_SOURCE}): not measured"
    dn = get_solver("dual-newton")
    states["dual-newton"] = dn.state(n, m, spec.settings_for(dn.name, dn.family))
    return states, note


def abi_overhead(stream: SubproblemStream, repeats: int) -> dict[str, Any]:
    """ns per QP of the null C solver, the null numba kernel, the example C solver and
    dual-newton on ``stream`` (one process, interleaved, minimum of ``repeats`` passes
    each); the ABI's overhead (null C − null numba) [ns], the example's ratio to
    dual-newton and the largest |x − x_dual-newton| of its answers. Without a C compiler:
    a "note" saying so, and no figures."""
    base: dict[str, Any] = {"stream": stream.scenario, "problems": len(stream), "rows": ROWS}
    cc = compiler()
    if cc is None:
        return {**base, "note": "no C compiler (cc or gcc) on PATH: the C ABI was not measured"}
    arrays = stream.arrays(slice(None))
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    with tempfile.TemporaryDirectory(prefix="rmpbench-abi-") as tmp:
        try:
            states, note = _states(Path(tmp), cc, n, m)
        except subprocess.CalledProcessError as exc:
            return {**base, "note": f"{cc} failed to build a C solver: {exc.stderr.strip()}"}
        # each row reads its own copy of the stream (a C solver reads the arrays it is
        # given, not copies of them, and may write into them; every row is served alike)
        own = {label: tuple(a.copy() for a in arrays) for label in states}
        outs = {label: _pass_output(K, n, m) for label in states}
        times = {label: [] for label in states}
        for r in range(repeats + 1):  # the first pass compiles and warms up
            for label, state in states.items():
                ns = _pass(state, own[label], outs[label])
                if r:
                    times[label].append(ns)
    ns = {label: min(t) for label, t in times.items()}
    result = {
        **base,
        "compiler": cc,
        "repeats": repeats,
        "ns_per_qp": ns,
        "note": note,
        "solved": {label: float(np.mean(o[1] == 0)) for label, o in outs.items()},
        "overhead_ns": ns["null C"] - ns["null numba"],
    }
    if "example C" in ns:
        result["example_ratio"] = ns["example C"] / ns["dual-newton"]
        x_c, x_dn = outs["example C"][0][:, :n], outs["dual-newton"][0][:, :n]
        result["example_max_x_difference"] = float(np.max(np.abs(x_c - x_dn)))
    return result
