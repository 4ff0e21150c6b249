"""The bench's measurements of one solver: per-QP times on a stream, a closed loop, the fixed
cost of a step, ns per PLPE iteration and the parallel batch rate."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from rmpbench.compiled.bundles import loop_output, loop_work, robot_bundle, scheme_bundle
from rmpbench.compiled.kernels import null_state
from rmpbench.compiled.loop import closed_loop, solve_parallel, solve_sequence, thread_count
from rmpbench.metrics import percentiles
from rmpbench.presets import load_preset
from rmpbench.registry import available_solvers, get_solver
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, private_arrays, solve_along
from rmpbench.tracking import reference_arrays, track
from rmpbench.words import Tier

COMPILED, PYTHON_API, SOLVER_INTERNAL = Tier.COMPILED, Tier.PYTHON_API, Tier.SOLVER_INTERNAL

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
    stream: SubproblemStream,
    solver: str,
    *,
    warm: bool,
    tier: str,
    sel=slice(None),
    preset: str = PRESET,
    settings: dict[str, Any] | None = None,
    slow_cap: int = SLOW_CAP,
) -> dict[str, Any]:
    """Per-QP time, iterations and accuracy of ``solver`` along ``stream`` in ``tier``.

    A warm-up pass over the first 50 QPs compiles and warms caches; then the pass over
    ``sel`` is measured. A solver slower than SLOW_NS_PER_QP in the warm-up is measured on
    the first ``slow_cap`` QPs only (the row's ``problems`` says how many). ``passed`` is
    the share of answers within the preset's success_tol of the verified optimum.
    """
    settings = settings or {}
    run = {"warm": warm, "tier": tier, **settings}
    warm_up = solve_along(stream, solver, preset, sel=slice(0, 50), **run)
    capped = sel == slice(None) and 1e9 * np.median(warm_up.time_s) > SLOW_NS_PER_QP
    if capped:
        sel = slice(0, slow_cap)
    along = solve_along(stream, solver, preset, sel=sel, **run)
    solved = along.status == Status.SOLVED
    row: dict[str, Any] = {
        "stream": stream.scenario,
        "solver": solver,
        "tier": tier,
        "start": "warm" if warm else "cold",
        "problems": int(along.status.shape[0]),
        "capped": bool(capped and len(stream) > slow_cap),
        "solved": float(np.mean(solved)),
        "passed": float(np.mean(along.passed)),
        "success_tol": along.success_tol,
        "worst_x_error": float(np.max(along.x_error[solved], initial=0.0))
        if solved.any()
        else float("inf"),
        "p99_x_error": float(np.quantile(along.x_error, 0.99, method="higher")),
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
        m_eq = scenario.task.equality_rows(rb.m)
        out, work = loop_output(N, rb.n, rb.m), loop_work(rb.n, rb.m, m_eq)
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
    arrays = private_arrays(entry, arrays)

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
    entry = get_solver(solver)
    arrays = private_arrays(entry, arrays)  # the threads' chunks: that solver's own QPs
    states = tuple(entry.state(n, m, cfg, warm=False) for _ in range(thread_count()))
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
