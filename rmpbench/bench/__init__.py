"""``rmpbench bench``: where the time goes, measured like for like, in one process and run.

Every figure carries its timing tier, and figures are ranked only within a tier, and only
among answers within the preset's success_tol of the verified optimum:

- ``compiled``: no Python per solve. The six PLPE methods, the structured method and the
  compiled-tier adapters (``daqp-compiled``, ``osqp-compiled``, ``quadprog-compiled``, and
  any C-ABI or numba plug-in), each QP timed inside the compiled pass by a nanosecond
  clock, and each closed loop run whole in compiled code;
- ``python-api``: a call per QP (or per step) through qpsolvers or ``rmpbench.solve``;
- ``solver-internal``: the solver's own clock, read in the python-api runs.

Measured, at preset "high", on the streams of :data:`STREAMS`: ns per QP (median, p50,
p99, max) cold and warm, iterations, the worst ‖x − x*‖∞ against the verified optimum;
closed-loop ns per step; the fixed cost of a step with no solver (the null kernel); the C
ABI's cost per call (a null C solver against the null kernel) and the example C solver
against dual-newton (:mod:`rmpbench.bench.abi`); ns per
iteration of the PLPE methods; the parallel batch rate; the time–accuracy front of the
compiled tier; a scaling study on the planar n-link arm; and JIT start-up in fresh
processes. :func:`run_bench` returns the results as a dict (bench.json);
:mod:`rmpbench.report.bench` renders it. What is measured, and how much, is data:
solvers/run/bench.toml.
"""

from __future__ import annotations

from typing import Any

from rmpbench.bench.abi import abi_overhead
from rmpbench.bench.front import bench_front
from rmpbench.bench.measure import (
    COMPILED,
    PRESET,
    PYTHON_API,
    PYTHON_API_PEERS,
    SOLVER_INTERNAL,
    STREAMS,
    batch_rate,
    bench_loop,
    bench_stream,
    compiled_solvers,
    fixed_cost,
    ns_per_iteration,
)
from rmpbench.bench.scaling import bench_scaling, fit_exponents, planar_scenario
from rmpbench.bench.startup import bench_jit
from rmpbench.data import data_dir, read_toml
from rmpbench.environment import environment
from rmpbench.plpe.methods import METHODS
from rmpbench.quick import quick_scenario
from rmpbench.registry import available_solvers
from rmpbench.scenario import load_scenario
from rmpbench.stream import subproblems


def bench_settings(quick: bool = False) -> dict[str, Any]:
    """solvers/run/bench.toml's [bench], with its [quick] over it when ``quick``."""
    raw = read_toml(data_dir("solvers") / "run" / "bench.toml")
    out = dict(raw.get("bench", {}))
    if quick:
        out.update(raw.get("quick", {}))
    return out


def _scenario(name: str, quick: bool):
    sc = load_scenario(name)
    return quick_scenario(sc) if quick else sc


def _streams(result: dict, quick: bool, progress) -> dict:
    streams = {}
    for name in STREAMS:
        sc = _scenario(name, quick)
        progress(f"stream {name} ({sc.steps} steps)")
        streams[name] = subproblems(sc)
        result["streams"].append({"name": name, **sc.settings(), "problems": len(streams[name])})
    return streams


def _stream_rows(streams: dict, compiled: list[str], peers: list[str], cfg: dict, progress):
    rows = []
    for name, stream in streams.items():
        for solver in compiled:
            progress(f"{name}: {solver} (compiled, cold and warm)")
            rows += [bench_stream(stream, solver, warm=w, tier=COMPILED) for w in (False, True)]
        for solver in peers:
            progress(f"{name}: {solver} (python-api)")
            sel = slice(0, cfg["python_api_qps"])
            rows.append(bench_stream(stream, solver, warm=True, tier=PYTHON_API, sel=sel))
    return rows


def _loop_rows(result: dict, compiled, peers, cfg: dict, quick: bool, progress) -> list[dict]:
    rows = []
    capped = {r["solver"] for r in result["stream_rows"] if r["tier"] == COMPILED and r["capped"]}
    for name in STREAMS:
        sc = _scenario(name, quick)
        for solver in compiled:
            progress(f"{name}: {solver} closed loop (compiled)")
            repeats, steps = (1, 2000) if solver in capped else (cfg["repeats"], None)
            rows.append(bench_loop(sc, solver, tier=COMPILED, repeats=repeats, max_steps=steps))
        for solver in peers:
            progress(f"{name}: {solver} closed loop (python-api)")
            steps = cfg["python_api_steps"]
            rows.append(bench_loop(sc, solver, tier=PYTHON_API, repeats=1, max_steps=steps))
    return rows


def run_bench(*, quick: bool = False, progress=print) -> dict[str, Any]:
    """Run every measurement; the result (what bench.json holds)."""
    from rmpbench.run_config import load_profile

    cfg = bench_settings(quick)
    compiled = compiled_solvers()
    peers = [s for s in PYTHON_API_PEERS if s in available_solvers()]
    result: dict[str, Any] = {
        "environment": environment(),
        "preset": PRESET,
        "quick": quick,
        "repeats": cfg["repeats"],
        "settings": cfg,
        "streams": [],
    }
    streams = _streams(result, quick, progress)
    result["stream_rows"] = _stream_rows(streams, compiled, peers, cfg, progress)
    result["loop_rows"] = _loop_rows(result, compiled, peers, cfg, quick, progress)
    first = _scenario(STREAMS[0], quick)
    progress("fixed cost of a step (null kernel)")
    result["fixed_cost_ns"] = fixed_cost(first, cfg["repeats"])
    progress("C ABI: the null C solver against the null kernel, the example against dual-newton")
    result["abi"] = abi_overhead(streams[STREAMS[0]], 4 * cfg["repeats"])
    progress("ns per iteration, batch")
    stream0, sample = streams[STREAMS[0]], cfg["iteration_sample"]
    result["ns_per_iteration"] = [
        ns_per_iteration(stream0, m, cfg["repeats"], sample) for m in METHODS
    ]
    # OSQP's wheel keeps one global SIGINT handler per solve: not for several threads at once
    parallel = [s for s in compiled if s != "osqp-compiled"]
    result["batch"] = [batch_rate(stream0, s, cfg["repeats"], sample) for s in parallel]
    front = load_profile(quick).front
    result["front_rows"] = bench_front(
        stream0, compiled, front, cap=cfg["front_cap"], progress=progress
    )
    progress("scaling")
    scaling_solvers = [*compiled, *(s for s in ("daqp", "osqp", "quadprog") if s in peers)]
    sizes, steps, budget = cfg["scaling_sizes"], cfg["scaling_steps"], cfg["scaling_budget"]
    result["scaling"] = bench_scaling(sizes, scaling_solvers, steps, budget=budget)
    result["scaling_exponents"] = fit_exponents(result["scaling"])
    progress("JIT start-up")
    result["jit"] = bench_jit(compiled if not quick else ("E47", "daqp-compiled"))
    return result


__all__ = [
    "COMPILED",
    "PRESET",
    "PYTHON_API",
    "SOLVER_INTERNAL",
    "STREAMS",
    "abi_overhead",
    "batch_rate",
    "bench_front",
    "bench_jit",
    "bench_loop",
    "bench_scaling",
    "bench_settings",
    "bench_stream",
    "compiled_solvers",
    "fit_exponents",
    "fixed_cost",
    "ns_per_iteration",
    "planar_scenario",
    "run_bench",
]
