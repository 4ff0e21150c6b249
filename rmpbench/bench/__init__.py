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

from collections.abc import Callable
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
from rmpbench.jit_cache import sources_digest
from rmpbench.plpe.methods import METHODS
from rmpbench.quick import quick_scenario
from rmpbench.registry import available_solvers
from rmpbench.run_config import load_profile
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


def bench_identity(cfg: dict, quick: bool, compiled: list[str], peers: list[str]) -> dict:
    """What a bench's figures depend on, beside the moment they are taken at: the package's
    sources, the machine, the package versions, the settings and the solvers. An
    interrupted bench is resumed only by a bench of the same identity."""
    env = environment()
    machine = {k: env[k] for k in ("host", "cpu", "cores", "python", "packages")}
    solvers = {"compiled": list(compiled), "peers": list(peers)}
    return {"sources": sources_digest(), **machine, "quick": quick, "settings": cfg, **solvers}


def _phases(result: dict, streams: dict, compiled, peers, cfg: dict, quick: bool, progress):
    """The bench's phases in order: (key of the result, what progress says, its compute)."""
    first, stream0, reps = _scenario(STREAMS[0], quick), streams[STREAMS[0]], cfg["repeats"]
    sample = cfg["iteration_sample"]
    # OSQP's wheel keeps one global SIGINT handler per solve: not for several threads at once
    parallel = [s for s in compiled if s != "osqp-compiled"]
    front = load_profile(quick).front
    scaling_solvers = [*compiled, *(s for s in ("daqp", "osqp", "quadprog") if s in peers)]
    sizes, steps, budget = cfg["scaling_sizes"], cfg["scaling_steps"], cfg["scaling_budget"]
    jit_solvers = compiled if not quick else ("E47", "daqp-compiled")
    abi = "C ABI: the null C solver against the null kernel, the example against dual-newton"
    return [
        ("stream_rows", None, lambda: _stream_rows(streams, compiled, peers, cfg, progress)),
        ("loop_rows", None, lambda: _loop_rows(result, compiled, peers, cfg, quick, progress)),
        ("fixed_cost_ns", "fixed cost of a step (null kernel)", lambda: fixed_cost(first, reps)),
        ("abi", abi, lambda: abi_overhead(stream0, cfg["abi_passes"])),
        (
            "ns_per_iteration",
            "ns per iteration, batch",
            lambda: [ns_per_iteration(stream0, m, reps, sample) for m in METHODS],
        ),
        ("batch", None, lambda: [batch_rate(stream0, s, reps, sample) for s in parallel]),
        (
            "front_rows",
            None,
            lambda: bench_front(stream0, compiled, front, cap=cfg["front_cap"], progress=progress),
        ),
        ("scaling", "scaling", lambda: bench_scaling(sizes, scaling_solvers, steps, budget=budget)),
        ("jit", "JIT start-up", lambda: bench_jit(jit_solvers)),
    ]


def run_bench(
    *,
    quick: bool = False,
    progress: Callable[[str], None] = print,
    kept: dict[str, Any] | None = None,
    save: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run every measurement; the result (what bench.json holds).

    ``save(result)`` is called after each phase with what is measured so far; ``kept`` is
    such a saved result of an interrupted bench: its phases are kept, and only the rest are
    measured, where its identity (:func:`bench_identity`) is this bench's (else it is
    measured afresh, and progress says so).
    """
    cfg = bench_settings(quick)
    compiled = compiled_solvers()
    peers = [s for s in PYTHON_API_PEERS if s in available_solvers()]
    identity = bench_identity(cfg, quick, compiled, peers)
    result: dict[str, Any] = {"environment": environment(), "preset": PRESET, "quick": quick}
    result.update(repeats=cfg["repeats"], settings=cfg, identity=identity)
    if kept is not None and kept.get("identity") == identity:
        fresh = ("environment", "streams", "kept_phases")
        result.update({k: v for k, v in kept.items() if k not in fresh})
    elif kept is not None:
        progress("the interrupted bench is of other sources, settings or machine: measured afresh")
    result["streams"], result["kept_phases"] = [], []
    streams = _streams(result, quick, progress)
    for key, message, compute in _phases(result, streams, compiled, peers, cfg, quick, progress):
        if key in result:
            progress(f"{key}: kept from the interrupted bench")
            result["kept_phases"].append(key)
            continue
        if message:
            progress(message)
        result[key] = compute()
        if save is not None:
            save(result)
    result["scaling_exponents"] = fit_exponents(result["scaling"])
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
    "bench_identity",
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
