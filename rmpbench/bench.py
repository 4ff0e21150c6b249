"""``rmpbench bench``: where the time goes, measured like for like, in one process and run.

Every figure carries its timing tier, and figures are ranked only within a tier:

- ``compiled``: no Python per solve. The six PLPE methods and the compiled-tier adapters
  (``daqp-compiled``, ``osqp-compiled``, ``quadprog-compiled``), each QP timed inside the
  compiled pass by a nanosecond clock, and each closed loop run whole in compiled code;
- ``python-api``: a call per QP (or per step) through qpsolvers or ``rmpbench.solve``;
- ``solver-internal``: the solver's own clock, read in the python-api runs.

Measured, at preset "high", on the streams of :data:`STREAMS`: ns per QP (median, p50,
p99, max) cold and warm, iterations, the worst ‖x − x*‖∞ against the verified optimum;
closed-loop ns per step; the fixed cost of a step with no solver (the null kernel); ns per
iteration of the PLPE methods; the parallel batch rate; a scaling study on the planar
n-link arm; and JIT start-up in fresh processes. :func:`run_bench` returns the results as
a dict (bench.json); :mod:`rmpbench.report.bench` renders it.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.compiled.bundles import loop_output, loop_work, robot_bundle, scheme_bundle
from rmpbench.compiled.kernels import null_state
from rmpbench.compiled.loop import closed_loop, solve_parallel, solve_sequence, thread_count
from rmpbench.environment import environment
from rmpbench.metrics import percentiles
from rmpbench.plpe.methods import METHODS
from rmpbench.presets import load_preset
from rmpbench.registry import available_solvers, get_solver
from rmpbench.scenario import load_scenario, parse_scenario
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, solve_along, subproblems
from rmpbench.tracking import COMPILED, PYTHON_API, SOLVER_INTERNAL, reference_arrays, track

PRESET = "high"
#: The streams of the like-for-like comparison (the paper's path and two with active limits).
STREAMS = ("four_petals", "four_petals_joint5_limit", "five_star_joint5_limit")
#: Solvers also measured through the Python API, beside their compiled counterparts.
PYTHON_API_PEERS = ("E47", "daqp", "osqp", "quadprog")


def compiled_solvers() -> list[str]:
    """Every registered solver with a compiled kernel (the six methods first)."""
    return [s for s in available_solvers() if getattr(get_solver(s), "has_kernel", False)]


def _ns(values) -> dict[str, float]:
    """Median, p50, p99 and max of times [s], in ns."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v) & (v >= 0)]
    if not v.size:
        return {"median": float("nan"), "p50": float("nan"), "p99": float("nan"), "max": np.nan}
    p = percentiles(v)
    return {"median": 1e9 * float(np.median(v)), **{k: 1e9 * x for k, x in p.items()}}


#: ns per QP (median of the warm-up) above which a solver is measured on the first SLOW_CAP
#: QPs and closed-loop steps only, once: M3 needs about 9 ms per QP, and 15 000 of them per
#: pass, cold and warm, on three streams, would take most of an hour.
SLOW_NS_PER_QP = 1e6
SLOW_CAP = 2000


def bench_stream(
    stream: SubproblemStream, solver: str, *, warm: bool, tier: str, sel=slice(None)
) -> dict[str, Any]:
    """Per-QP time, iterations and accuracy of ``solver`` along ``stream`` in ``tier``.

    A warm-up pass over the first 50 QPs compiles and warms caches; then the pass over
    ``sel`` is measured. A solver slower than SLOW_NS_PER_QP in the warm-up is measured on
    the first SLOW_CAP QPs only (the row's ``problems`` says how many).
    """
    warm_up = solve_along(stream, solver, PRESET, warm=warm, tier=tier, sel=slice(0, 50))
    capped = sel == slice(None) and 1e9 * np.median(warm_up.time_s) > SLOW_NS_PER_QP
    if capped:
        sel = slice(0, SLOW_CAP)
    along = solve_along(stream, solver, PRESET, warm=warm, tier=tier, sel=sel)
    solved = along.status == Status.SOLVED
    row: dict[str, Any] = {
        "stream": stream.scenario,
        "solver": solver,
        "tier": tier,
        "start": "warm" if warm else "cold",
        "problems": int(along.status.shape[0]),
        "capped": bool(capped and len(stream) > SLOW_CAP),
        "solved": float(np.mean(solved)),
        "passed": float(np.mean(along.passed)),
        "worst_x_error": float(np.max(along.x_error[solved], initial=0.0))
        if solved.any()
        else float("inf"),
        "iterations_mean": float(np.mean(along.iterations[along.iterations >= 0]))
        if np.any(along.iterations >= 0)
        else None,
        "ns_per_qp": _ns(along.time_s),
    }
    if tier == PYTHON_API and np.isfinite(along.internal_s).any():
        row["ns_per_qp_solver_internal"] = _ns(along.internal_s)
    return row


def bench_loop(scenario, solver: str, *, tier: str, repeats: int, max_steps=None) -> dict:
    """Closed-loop ns per step (median over untimed repeats) and per-step latency (a timed
    pass) of ``solver`` in ``tier``."""
    track(scenario, solver, preset=PRESET, tier=tier, max_steps=20)
    runs = [
        track(scenario, solver, preset=PRESET, tier=tier, max_steps=max_steps)
        for _ in range(repeats)
    ]
    per_step = [tr.total_time / tr.steps for tr in runs]
    timed = track(
        scenario, solver, preset=PRESET, tier=tier, max_steps=max_steps, record_times=True
    )
    row = {
        "scenario": scenario.name,
        "solver": solver,
        "tier": tier,
        "steps": runs[0].steps,
        "failed_steps": runs[0].n_failed_steps,
        "ns_per_step": {
            "median": 1e9 * statistics.median(per_step),
            "min": 1e9 * min(per_step),
            "max": 1e9 * max(per_step),
        },
        "solve_latency_ns": _ns(timed.step_time),
        "iterations_mean": float(np.mean(runs[0].iterations[runs[0].iterations >= 0]))
        if np.any(runs[0].iterations >= 0)
        else None,
    }
    if tier == PYTHON_API and np.isfinite(timed.internal_time).any():
        row["solve_latency_ns_solver_internal"] = _ns(timed.internal_time)
    return row


def fixed_cost(scenario, repeats: int) -> dict[str, float]:
    """ns per closed-loop step with the null kernel: FK, Jacobian, QP data and integration,
    and no solver (the compiled tier's floor)."""
    rb = scenario.robot
    _, r_d, rdot_d = reference_arrays(scenario)
    N = r_d.shape[0] - 1
    args = (robot_bundle(rb), scheme_bundle(scenario), null_state(), r_d, rdot_d)
    times = []
    for _ in range(repeats + 1):
        out, work = loop_output(N, rb.n, rb.m), loop_work(rb.n, rb.m)
        t0 = time.perf_counter()
        closed_loop(*args, out, work, 0)
        times.append(time.perf_counter() - t0)
    per = [1e9 * t / N for t in times[1:]]
    return {"median": statistics.median(per), "min": min(per), "max": max(per), "steps": N}


def ns_per_iteration(stream: SubproblemStream, method: str, repeats: int, sample: int) -> dict:
    """ns per iteration of a PLPE method: serial cold solves of every ``sample``-th QP,
    minus a pass that stops after the first residual (factorisation and setup only),
    divided by the iterations done (compiled tier)."""
    arrays = stream.arrays(slice(None, None, sample))
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    cfg = load_preset(PRESET).settings_for(method)
    entry = get_solver(method)

    def passes(settings):
        state = entry.state(n, m, settings, warm=False)
        out = []
        for _ in range(repeats + 1):
            U = np.zeros((K, n + m))
            st, it = np.zeros(K, dtype=np.int64), np.zeros(K, dtype=np.int64)
            t0 = time.perf_counter()
            ns, internal = np.zeros(K, dtype=np.int64), np.zeros(K)
            solve_sequence(state, *arrays, U, st, it, ns, internal, False, 0)
            out.append(time.perf_counter() - t0)
        return statistics.median(out[1:]), it

    full, iterations = passes(cfg)
    setup, _ = passes(dict(cfg, tol=1e300))
    total = int(iterations.sum())
    return {
        "method": method,
        "problems": K,
        "iterations_mean": total / K,
        "ns_per_iteration": 1e9 * (full - setup) / max(total, 1),
        "ns_setup_per_qp": 1e9 * setup / K,
    }


def batch_rate(stream: SubproblemStream, solver: str, repeats: int, sample: int) -> dict:
    """Problems per second of cold solves on every thread (the compiled serial pass on one
    chunk per thread, without the GIL; one state each)."""
    arrays = stream.arrays(slice(None, None, sample))
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    cfg = load_preset(PRESET).settings_for(solver)
    states = tuple(get_solver(solver).state(n, m, cfg, warm=False) for _ in range(thread_count()))
    rates = []
    for _ in range(repeats + 1):
        U = np.zeros((K, n + m))
        st, it = np.zeros(K, dtype=np.int64), np.zeros(K, dtype=np.int64)
        t0 = time.perf_counter()
        solve_parallel(states, *arrays, U, st, it)
        rates.append(K / (time.perf_counter() - t0))
    rates = rates[1:]
    return {
        "solver": solver,
        "threads": len(states),
        "problems": K,
        "problems_per_s": {
            "median": statistics.median(rates),
            "min": min(rates),
            "max": max(rates),
        },
        "solved": float(np.mean(st == Status.SOLVED)),
    }


def planar_scenario(n: int, T: float = 15.0, tau: float = 1e-3):
    """The scaling scenario: a planar n-link arm tracing a 0.1 m circle."""
    raw = {
        "scenario": {"T": T, "tau": tau, "lambda": 4.0},
        "robot": {"name": "planar", "params": {"n": n}},
        "path": {"kind": "circle", "size": 0.1, "plane": "xy"},
    }
    return parse_scenario(raw, f"planar{n} (built in rmpbench.bench)", f"planar{n}_circle")


def bench_scaling(sizes, solvers, steps: int, budget: float) -> list[dict[str, Any]]:
    """Closed-loop µs per step against n, each solver in its own tier (compiled where it has
    a kernel, else python-api); a solver over ``budget`` seconds at one size is not run at
    larger sizes (and the row says so)."""
    rows = []
    skipped: dict[str, int] = {}
    for n in sizes:
        sc = planar_scenario(n)
        for name in solvers:
            tier = COMPILED if getattr(get_solver(name), "has_kernel", False) else PYTHON_API
            row = {"n": n, "solver": name, "tier": tier}
            if name in skipped:
                rows.append(
                    {
                        **row,
                        "us_per_step": None,
                        "note": f"over {budget:g} s at n = {skipped[name]}",
                    }
                )
                continue
            track(sc, name, preset=PRESET, tier=tier, max_steps=20)
            tr = track(sc, name, preset=PRESET, tier=tier, max_steps=steps)
            known = tr.iterations[tr.iterations >= 0]
            rows.append(
                {
                    **row,
                    "us_per_step": 1e6 * tr.total_time / tr.steps,
                    "iterations_mean": float(known.mean()) if known.size else None,
                    "steps": tr.steps,
                    "failed_steps": tr.n_failed_steps,
                    "note": "",
                }
            )
            if tr.total_time > budget:
                skipped[name] = n
    return rows


def fit_exponents(rows) -> dict[str, float]:
    """Least-squares slope of log(µs per step) against log(n), per solver, over the sizes at
    which every step was solved."""
    out = {}
    for name in dict.fromkeys(r["solver"] for r in rows):
        pts = [
            (r["n"], r["us_per_step"])
            for r in rows
            if r["solver"] == name and r["us_per_step"] and not r.get("failed_steps")
        ]
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            out[name] = float(np.polyfit(x, y, 1)[0])
    return out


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


def run_bench(out: str | Path, *, quick: bool = False, progress=print) -> Path:
    """Run every measurement, write bench.json, and render bench.md and its figures."""
    from rmpbench.report.bench import write_bench

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    repeats = 3 if quick else 5
    tau = {"tau": 0.005} if quick else {}
    compiled = compiled_solvers()
    peers = [s for s in PYTHON_API_PEERS if s in available_solvers()]
    result: dict[str, Any] = {
        "environment": environment(),
        "preset": PRESET,
        "quick": quick,
        "repeats": repeats,
        "streams": [],
        "stream_rows": [],
        "loop_rows": [],
    }
    streams = {}
    for name in STREAMS:
        sc = load_scenario(name, **tau)
        progress(f"stream {name} ({sc.steps} steps)")
        streams[name] = subproblems(sc)
        result["streams"].append({"name": name, **sc.settings(), "problems": len(streams[name])})
    api_sel = slice(0, 500 if quick else 2000)
    for name, stream in streams.items():
        for solver in compiled:
            progress(f"{name}: {solver} (compiled, cold and warm)")
            for warm in (False, True):
                result["stream_rows"].append(bench_stream(stream, solver, warm=warm, tier=COMPILED))
        for solver in peers:
            progress(f"{name}: {solver} (python-api)")
            row = bench_stream(stream, solver, warm=True, tier=PYTHON_API, sel=api_sel)
            result["stream_rows"].append(row)
    loop_steps = 500 if quick else 2000
    capped = {r["solver"] for r in result["stream_rows"] if r["tier"] == COMPILED and r["capped"]}
    for name in STREAMS:
        sc = load_scenario(name, **tau)
        for solver in compiled:
            progress(f"{name}: {solver} closed loop (compiled)")
            slow = solver in capped
            row = bench_loop(
                sc,
                solver,
                tier=COMPILED,
                repeats=1 if slow else repeats,
                max_steps=SLOW_CAP if slow else None,
            )
            result["loop_rows"].append(row)
        for solver in peers:
            progress(f"{name}: {solver} closed loop (python-api)")
            result["loop_rows"].append(
                bench_loop(sc, solver, tier=PYTHON_API, repeats=1, max_steps=loop_steps)
            )
    first = load_scenario(STREAMS[0], **tau)
    progress("fixed cost of a step (null kernel)")
    result["fixed_cost_ns"] = fixed_cost(first, repeats)
    progress("ns per iteration, batch")
    sample = 5 if quick else 10
    result["ns_per_iteration"] = [
        ns_per_iteration(streams[STREAMS[0]], m, repeats, sample) for m in METHODS
    ]
    # OSQP's wheel keeps one global SIGINT handler per solve: not for several threads at once
    parallel = [s for s in compiled if s != "osqp-compiled"]
    result["batch"] = [batch_rate(streams[STREAMS[0]], s, repeats, sample) for s in parallel]
    progress("scaling")
    sizes = (4, 8, 16, 32) if quick else (4, 8, 16, 32, 64)
    scaling_solvers = [*compiled, *(s for s in ("daqp", "osqp", "quadprog") if s in peers)]
    result["scaling"] = bench_scaling(sizes, scaling_solvers, 100 if quick else 500, budget=20.0)
    result["scaling_exponents"] = fit_exponents(result["scaling"])
    progress("JIT start-up")
    result["jit"] = bench_jit()
    (out / "bench.json").write_text(json.dumps(result, indent=2, default=float))
    return write_bench(result, out)


__all__ = [
    "COMPILED",
    "PYTHON_API",
    "SOLVER_INTERNAL",
    "bench_loop",
    "bench_stream",
    "fit_exponents",
    "fixed_cost",
    "ns_per_iteration",
    "planar_scenario",
    "run_bench",
]
