"""``rmpbench bench``: where the time goes, measured in one process and one run.

For every PLPE method and every backend (qpsolvers path and native adapters), at preset
"high" on the paper's four-petal scenario:

- ns per iteration (PLPE): compiled cold solves of the subproblem stream, the time of a
  factorisation-only pass subtracted, divided by the iterations done;
- µs per warm-started solve along the path: each QP of the stream from the previous answer;
- closed-loop µs per step and ms per trajectory: :func:`rmpbench.simulate.track`;
- batch problems/s (PLPE): the whole stream, cold, on every thread (numba ``prange``);
- the worst ‖x − x*‖∞ on the stream (equal accuracy is part of the comparison);
- the ratio to the fastest off-the-shelf solver (qpsolvers path) and to the fastest native
  adapter in the same run.

Every figure is a median over repeats after a warm-up, with min and max. A scaling study on
the planar n-link arm (n = 4 … 64) fits the exponent of µs per step against n. JIT compile
time is measured separately in fresh subprocesses (empty, then warm numba cache).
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

from rmpbench.environment import environment
from rmpbench.plpe.batch import solve_stream
from rmpbench.plpe.methods import METHOD_CODES, METHODS
from rmpbench.presets import load_preset
from rmpbench.reference import ReferenceFailure
from rmpbench.registry import available_solvers, get_solver, solve_qp
from rmpbench.scenario import load_scenario, parse_scenario
from rmpbench.simulate import subproblems, track

PRESET = "high"


def _spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


#: A measurement whose warm-up call takes longer than this [s] is repeated once only.
SLOW_CALL = 10.0


def _timed(repeats: int, fn, *args, **kwargs) -> list[float]:
    """Wall times [s] of ``repeats`` calls of fn(*args, **kwargs) after one warm-up call
    (one call only when the warm-up took longer than SLOW_CALL)."""
    t0 = time.perf_counter()
    fn(*args, **kwargs)  # warm-up (compilation, caches)
    if time.perf_counter() - t0 > SLOW_CALL:
        repeats = 1
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args, **kwargs)
        out.append(time.perf_counter() - t0)
    return out


def _fields(stream, sel):
    return tuple(
        np.ascontiguousarray(getattr(stream, f)[sel]) for f in ("P", "q", "A", "b", "lb", "ub")
    )


def bench_plpe(stream, scenario, repeats: int, sample: int, run: int) -> list[dict[str, Any]]:
    """Per-method figures for the six PLPE methods.

    Cold solves and the batch use every ``sample``-th QP of the stream (independent
    problems); warm-started solves the first ``run`` consecutive QPs; the closed loop the
    whole trajectory.
    """
    cfg = load_preset(PRESET).plpe
    fields = _fields(stream, slice(None, None, sample))
    along = _fields(stream, slice(0, run))
    x_along = stream.x_ref[:run]
    K = fields[1].shape[0]
    Kw = along[1].shape[0]
    n = stream.q.shape[1]
    rows = []
    for method in METHODS:
        code = METHOD_CODES[method]
        # ns per iteration: serial cold solves minus a factorisation-only pass (max_iter 0)
        zero = dict(cfg, max_iter=0)
        t_cold = _timed(repeats, _serial_cold, code, fields, cfg)
        t_zero = _timed(repeats, _serial_cold, code, fields, zero)
        _, st_cold, it_cold = _serial_cold(code, fields, cfg)
        iters = int(it_cold.sum())
        ns_iter = 1e9 * (statistics.median(t_cold) - statistics.median(t_zero)) / max(iters, 1)
        # warm-started along the path
        t_warm = _timed(repeats, solve_stream, code, *along, cfg, warm=True)
        U_w, st_w, it_w = solve_stream(code, *along, cfg, warm=True)
        err_w = float(np.max(np.abs(U_w[:, :n] - x_along)[st_w == 0], initial=0.0))
        # batch, cold, all threads
        t_batch = _timed(repeats, solve_stream, code, *fields, cfg, warm=False)
        # closed loop
        first = track(scenario, method, preset=PRESET)
        reps = 1 if first.total_time > SLOW_CALL else repeats
        loops = [track(scenario, method, preset=PRESET) for _ in range(reps)]
        t_loop = [tr.total_time for tr in loops]
        steps = scenario.steps
        rows.append(
            {
                "solver": method,
                "family": "plpe",
                "ns_per_iteration": ns_iter,
                "iterations_cold_mean": float(it_cold.mean()),
                "solved_cold": float(np.mean(st_cold == 0)),
                "us_per_warm_solve": {k: 1e6 * v / Kw for k, v in _spread(t_warm).items()},
                "iterations_warm_mean": float(it_w.mean()),
                "solved_warm": float(np.mean(st_w == 0)),
                "worst_x_error_warm": err_w,
                "us_per_step": {k: 1e6 * v / steps for k, v in _spread(t_loop).items()},
                "ms_per_trajectory": {k: 1e3 * v for k, v in _spread(t_loop).items()},
                "closed_loop_failed_steps": int(loops[0].n_failed_steps),
                "batch_problems_per_s": {
                    "median": K / statistics.median(t_batch),
                    "min": K / max(t_batch),
                    "max": K / min(t_batch),
                },
            }
        )
    return rows


def _serial_cold(code, fields, cfg):
    """Cold solves of every problem (each from U = 0) on one thread."""
    from numba import get_num_threads, set_num_threads

    threads = get_num_threads()
    set_num_threads(1)
    try:
        return solve_stream(code, *fields, cfg, warm=False)
    finally:
        set_num_threads(threads)


def bench_backend(
    name: str, stream, scenario, repeats: int, steps: int, run: int
) -> dict[str, Any]:
    """Per-backend figures: warm solves along the first ``run`` QPs of the stream, closed
    loop on the first ``steps`` steps."""
    K = min(len(stream), run)
    walls, solves, errs, solved = [], [], [], 0
    previous = None
    for k in range(K):
        qp = stream.qp(k)
        t0 = time.perf_counter()
        sol = solve_qp(name, qp, preset=PRESET, warm_start=previous)
        walls.append(time.perf_counter() - t0)
        if sol.solve_time:  # ProxQP reports 0 unless asked to time itself
            solves.append(sol.solve_time)
        if sol.solved:
            solved += 1
            errs.append(float(np.max(np.abs(sol.x - stream.x_ref[k]))))
            previous = sol
        else:
            previous = None
    loops = [track(scenario, name, preset=PRESET, max_steps=steps) for _ in range(repeats)]
    t_loop = [tr.total_time / (tr.t.shape[0] - 1) for tr in loops]
    return {
        "solver": name,
        "family": get_solver(name).family,
        "us_per_warm_solve": {
            "median": 1e6 * statistics.median(walls),
            "min": 1e6 * min(walls),
            "max": 1e6 * max(walls),
        },
        "us_solve_time_median": 1e6 * statistics.median(solves) if solves else None,
        "solved_warm": solved / K,
        "worst_x_error_warm": max(errs) if errs else float("inf"),
        "us_per_step": {k: 1e6 * v for k, v in _spread(t_loop).items()},
        "ms_per_trajectory": {k: 1e3 * v * scenario.steps for k, v in _spread(t_loop).items()},
        "closed_loop_steps_measured": int(loops[0].t.shape[0] - 1),
        "closed_loop_failed_steps": int(loops[0].n_failed_steps),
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
    """µs per closed-loop step against n; a solver that takes longer than ``budget`` seconds
    at one size is not run at larger sizes (and the row says so)."""
    rows = []
    skipped: dict[str, int] = {}
    for n in sizes:
        sc = planar_scenario(n)
        for name in solvers:
            if name in skipped:
                rows.append(
                    {
                        "n": n,
                        "solver": name,
                        "us_per_step": None,
                        "note": f"skipped: over {budget:g} s at n = {skipped[name]}",
                    }
                )
                continue
            track(sc, name, preset=PRESET, max_steps=20)
            tr = track(sc, name, preset=PRESET, max_steps=steps)
            per = tr.total_time / (tr.t.shape[0] - 1)
            known = tr.iterations[tr.iterations >= 0]
            rows.append(
                {
                    "n": n,
                    "solver": name,
                    "us_per_step": 1e6 * per,
                    "iterations_mean": float(known.mean()) if known.size else None,
                    "steps": int(tr.t.shape[0] - 1),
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
from rmpbench.scenario import load_scenario
from rmpbench.simulate import track
t1 = time.perf_counter()
track(load_scenario("four_petals"), "E47", preset="high", max_steps=10)
t2 = time.perf_counter()
rmpbench.solve("E47", *[__import__("numpy").eye(6), [0.0] * 6, [[1.0] + [0.0] * 5], [0.1],
               [-1.0] * 6, [1.0] * 6])
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def bench_jit() -> dict[str, Any]:
    """Start-up in fresh processes: with an empty numba cache, then with it filled."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("first_run", "cached_run"):
            t0 = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-c", _JIT_SNIPPET],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            total = time.perf_counter() - t0
            imp, loop, solve = (float(v) for v in res.stdout.split())
            out[label] = {
                "process_s": total,
                "import_s": imp,
                "first_track_E47_s": loop,
                "first_solve_E47_s": solve,
            }
    return out


def run_bench(out: str | Path, *, quick: bool = False, progress=print) -> Path:
    """Run every measurement and write bench.json, bench.md and scaling.png under ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    repeats = 3 if quick else 5
    scenario = load_scenario("four_petals", **({"tau": 0.01} if quick else {}))
    progress(f"subproblem stream of {scenario.name} ({scenario.steps} steps)")
    try:
        stream = subproblems(scenario)
    except ReferenceFailure as exc:
        raise RuntimeError(f"bench: the reference stream failed: {exc}") from exc
    progress("PLPE methods")
    sample, run = (5, 1500) if quick else (10, 3000)
    rows = bench_plpe(stream, scenario, repeats, sample, run)
    backends = [s for s in available_solvers() if get_solver(s).family in ("qpsolvers", "native")]
    loop_steps = 300 if quick else 2000
    for name in backends:
        progress(f"backend {name}")
        rows.append(bench_backend(name, stream, scenario, max(1, repeats - 2), loop_steps, run))
    _ratios(rows)
    progress("scaling")
    sizes = (4, 8, 16, 32) if quick else (4, 8, 16, 32, 64)
    fast = [r["solver"] for r in rows if r["family"] != "plpe"]
    scaling = bench_scaling(sizes, list(METHODS) + fast, 100 if quick else 500, budget=20.0)
    progress("JIT start-up")
    jit = bench_jit()
    result = {
        "environment": environment(),
        "preset": PRESET,
        "scenario": scenario.settings(),
        "stream_problems": len(stream),
        "repeats": repeats,
        "quick": quick,
        "cold_sample_every": sample,
        "warm_run": run,
        "backend_closed_loop_steps": loop_steps,
        "solvers": rows,
        "scaling": scaling,
        "scaling_exponents": fit_exponents(scaling),
        "jit": jit,
    }
    (out / "bench.json").write_text(json.dumps(result, indent=2, default=float))
    _plot_scaling(scaling, out / "scaling.png")
    md = out / "bench.md"
    md.write_text(render_markdown(result))
    return md


def _ratios(rows) -> None:
    def med(r):
        return r["us_per_step"]["median"]

    qps = [r for r in rows if r["family"] == "qpsolvers" and r["closed_loop_failed_steps"] == 0]
    nat = [r for r in rows if r["family"] == "native" and r["closed_loop_failed_steps"] == 0]
    best_q = min(qps, key=med) if qps else None
    best_n = min(nat, key=med) if nat else None
    for r in rows:
        r["speedup_vs_fastest_qpsolvers"] = med(best_q) / med(r) if best_q else None
        r["speedup_vs_fastest_native"] = med(best_n) / med(r) if best_n else None
        r["fastest_qpsolvers"] = best_q["solver"] if best_q else None
        r["fastest_native"] = best_n["solver"] if best_n else None


def _plot_scaling(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in dict.fromkeys(r["solver"] for r in rows):
        pts = [(r["n"], r["us_per_step"]) for r in rows if r["solver"] == name and r["us_per_step"]]
        if pts:
            style = "-o" if name in METHODS else "--s"
            ax.loglog(*zip(*pts, strict=True), style, ms=3, label=name)
    ax.set_xlabel("joints n (planar arm)")
    ax.set_ylabel("closed-loop µs per step")
    ax.set_title("Scaling with the number of joints (preset high)", fontsize=10)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(d, key="median", scale=1.0, digits=3):
    if d is None:
        return ""
    if isinstance(d, dict):
        return (
            f"{d[key] * scale:.{digits}g} [{d['min'] * scale:.{digits}g}, "
            f"{d['max'] * scale:.{digits}g}]"
        )
    return f"{d * scale:.{digits}g}"


def render_markdown(result: dict) -> str:
    """bench.md from bench.json's content."""
    env = result["environment"]
    lines = [
        "# rmpbench bench\n",
        f"{env['date']}; {env['cpu']} ({env['cores']} cores); Python {env['python']}; numba "
        f"{env['packages'].get('numba')}; qpsolvers {env['packages'].get('qpsolvers')}.",
        f"Preset `{result['preset']}`; scenario four_petals, {result['scenario']['steps']} "
        f"steps (τ = {result['scenario']['tau']:g} s); stream of {result['stream_problems']} "
        f"QPs (cold solves and the batch on every {result['cold_sample_every']}-th, warm "
        f"solves on the first {result['warm_run']} in sequence); medians over "
        f"{result['repeats']} repeats after a warm-up (one when a call takes over "
        f"{SLOW_CALL:g} s), [min, max] beside. "
        f"Off-the-shelf closed loops are timed on the first "
        f"{result['backend_closed_loop_steps']} steps and scaled to the trajectory.\n",
        "## PLPE methods\n",
        "| method | ns/iter | cold iters | µs/warm solve | warm iters | closed-loop µs/step |"
        " ms/trajectory | batch problems/s | worst ‖x−x*‖∞ | × fastest qpsolvers | "
        "× fastest native |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["solvers"]:
        if r["family"] != "plpe":
            continue
        lines.append(
            f"| {r['solver']} | {r['ns_per_iteration']:.0f} | {r['iterations_cold_mean']:.1f} | "
            f"{_fmt(r['us_per_warm_solve'])} | {r['iterations_warm_mean']:.1f} | "
            f"{_fmt(r['us_per_step'])} | {_fmt(r['ms_per_trajectory'])} | "
            f"{_fmt(r['batch_problems_per_s'], digits=3)} | {r['worst_x_error_warm']:.1e} | "
            f"{_fmt(r['speedup_vs_fastest_qpsolvers'])} | {_fmt(r['speedup_vs_fastest_native'])} |"
        )
    lines += [
        "\n## Off-the-shelf solvers\n",
        "| solver | path | µs/warm solve (wall) | solve_time µs (no wrapper) | solved | "
        "worst ‖x−x*‖∞ | closed-loop µs/step | ms/trajectory (scaled) | × fastest qpsolvers |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["solvers"]:
        if r["family"] == "plpe":
            continue
        lines.append(
            f"| {r['solver']} | {r['family']} | {_fmt(r['us_per_warm_solve'])} | "
            f"{_fmt(r['us_solve_time_median'])} | {r['solved_warm']:.3f} | "
            f"{r['worst_x_error_warm']:.1e} | {_fmt(r['us_per_step'])} | "
            f"{_fmt(r['ms_per_trajectory'])} | {_fmt(r['speedup_vs_fastest_qpsolvers'])} |"
        )
    some = result["solvers"][0]
    lines.append(
        f"\nFastest off-the-shelf in closed loop: `{some['fastest_qpsolvers']}` "
        f"(qpsolvers path), `{some['fastest_native']}` (native).\n"
    )
    lines += [
        "## Scaling (planar n-link arm, circle, preset high)\n",
        "| solver | "
        + " | ".join(f"n = {n}" for n in sorted({r["n"] for r in result["scaling"]}))
        + " | fitted exponent |",
    ]
    sizes = sorted({r["n"] for r in result["scaling"]})
    lines.append("|---|" + "---|" * (len(sizes) + 1))
    for name in dict.fromkeys(r["solver"] for r in result["scaling"]):
        cells = []
        for n in sizes:
            row = next(r for r in result["scaling"] if r["solver"] == name and r["n"] == n)
            it = row.get("iterations_mean")
            bad = row.get("failed_steps") or 0
            cells.append(
                "–"
                if not row["us_per_step"]
                else f"{row['us_per_step']:.3g}"
                + ("" if it is None else f" ({it:.0f} it)")
                + (f" **{bad} failed**" if bad else "")
            )
        exp = result["scaling_exponents"].get(name)
        lines.append(
            f"| {name} | " + " | ".join(cells) + f" | {'' if exp is None else f'{exp:.2f}'} |"
        )
    lines.append(
        "\nµs per closed-loop step (mean iterations per step); **failed**: steps not solved "
        "within max_iter (the loop then holds still, so such a time is not that of tracking "
        "the path; the exponent is fitted over the sizes without failures); – = not run "
        "(over the time budget at a smaller n)."
        "\n\n![scaling](scaling.png)\n"
    )
    jit = result["jit"]
    lines += [
        "## Start-up (fresh processes)\n",
        "| | process [s] | import [s] | first track(E47) [s] | first solve(E47) [s] |",
        "|---|---|---|---|---|",
    ]
    for label, d in jit.items():
        lines.append(
            f"| {label.replace('_', ' ')} | {d['process_s']:.2f} | {d['import_s']:.2f}"
            f" | {d['first_track_E47_s']:.2f} | {d['first_solve_E47_s']:.2f} |"
        )
    lines.append(
        "\nThe first run compiles the kernels it calls and stores them in numba's cache;"
        " later runs load them. The parallel batch kernels cannot be cached by numba "
        "and compile in every process that uses them.\n"
    )
    return "\n".join(lines) + "\n"
