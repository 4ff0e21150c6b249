"""bench.md and the bench figures, rendered from :func:`rmpbench.bench.run_bench`'s result.

Every time says its tier, and every ranking ("× fastest") is within one tier and one
stream or scenario, and counts only solvers whose answers are within the preset's
success_tol on at least :data:`SHARE` of the QPs (rmpbench.verdict's rule); the others are
listed after, with their share, and no ratio.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from rmpbench.front import pareto
from rmpbench.report.bench_abi import abi_section, abi_targets, target_row
from rmpbench.report.bench_figures import plot_front, plot_scaling
from rmpbench.words import TIERS as _TIERS
from rmpbench.words import Tier

#: The share of answers within success_tol a solver needs to be ranked.
SHARE = 0.99


def _g(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    return f"{value:.{digits}g}"


def _md(df: pd.DataFrame) -> str:
    return df.to_markdown(index=False) + "\n" if not df.empty else "_(none)_\n"


def stream_table(rows: list[dict], stream: str) -> pd.DataFrame:
    """One row per solver, tier and start on ``stream``: ns per QP and accuracy, with the
    ratio to the fastest of the same tier and start."""
    out = []
    for r in rows:
        if r["stream"] != stream:
            continue
        times = [(r["tier"], r["ns_per_qp"])]
        if "ns_per_qp_solver_internal" in r:
            times.append((Tier.SOLVER_INTERNAL, r["ns_per_qp_solver_internal"]))
        for tier, t in times:
            out.append(
                {
                    "tier": tier,
                    "start": r["start"],
                    "solver": r["solver"],
                    "ns/QP median": t["median"],
                    "p99": t["p99"],
                    "max": t["max"],
                    "iterations": r["iterations_mean"],
                    "within tol": r.get("passed", r["solved"]),
                    "worst ‖x−x*‖∞": r["worst_x_error"],
                    "QPs": r["problems"],
                }
            )
    df = pd.DataFrame(out)
    if df.empty:
        return df
    ok = df["within tol"] >= SHARE
    best = df[ok].groupby(["tier", "start"])["ns/QP median"].min()
    ratio = [
        row["ns/QP median"] / best.get((row["tier"], row["start"]), float("nan"))
        for _, row in df.iterrows()
    ]
    df["× fastest in tier"] = [
        _g(x) if good else f"not ranked ({w:.0%} within tol)"
        for x, good, w in zip(ratio, ok, df["within tol"], strict=True)
    ]
    df["_ranked"] = ~ok
    df["tier"] = pd.Categorical(df["tier"], _TIERS, ordered=True)
    df = df.sort_values(["tier", "start", "_ranked", "ns/QP median"]).drop(columns="_ranked")
    df["within tol"] = [f"{v:.0%}" for v in df["within tol"]]
    return _formatted(df)


def loop_table(rows: list[dict], scenario: str, accuracy: dict | None = None) -> pd.DataFrame:
    """Closed loops of ``scenario``: ns per step, per-step solve latency, iterations, with
    the ratio to the fastest loop of the same tier; a loop with failed steps, or of a solver
    whose answers on the scenario's stream (warm, ``accuracy``: (solver, tier) → share
    within success_tol) miss the tolerance on more than 1 − SHARE of the QPs, is not
    ranked."""
    accuracy = accuracy or {}
    out = []
    for r in rows:
        if r["scenario"] != scenario:
            continue
        lat = r["solve_latency_ns"]
        out.append(
            {
                "tier": r["tier"],
                "solver": r["solver"],
                "ns/step": r["ns_per_step"]["median"],
                "solve p50 ns": lat["p50"],
                "p99": lat["p99"],
                "max": lat["max"],
                "iterations": r["iterations_mean"],
                "failed steps": r["failed_steps"],
                "steps": r["steps"],
            }
        )
    df = pd.DataFrame(out)
    if df.empty:
        return df
    share = [accuracy.get((s, t), 1.0) for s, t in zip(df["solver"], df["tier"], strict=True)]
    ok = (df["failed steps"] == 0) & (pd.Series(share, index=df.index) >= SHARE)
    best = df[ok].groupby("tier")["ns/step"].min()
    ratio = df["ns/step"] / df["tier"].map(best)
    df["× fastest in tier"] = [
        _g(x)
        if good
        else ("not ranked (failed steps)" if f else f"not ranked ({w:.0%} within tol)")
        for x, good, f, w in zip(ratio, ok, df["failed steps"], share, strict=True)
    ]
    df["_ranked"] = ~ok
    df["tier"] = pd.Categorical(df["tier"], _TIERS, ordered=True)
    return _formatted(df.sort_values(["tier", "_ranked", "ns/step"]).drop(columns="_ranked"))


def stream_accuracy(rows: list[dict], stream: str) -> dict[tuple[str, str], float]:
    """(solver, tier) → the share of warm answers within success_tol on ``stream``."""
    return {
        (r["solver"], r["tier"]): r.get("passed", r["solved"])
        for r in rows
        if r["stream"] == stream and r["start"] == "warm"
    }


def front_table(rows: list[dict]) -> pd.DataFrame:
    """Every point of the bench's front (compiled tier, warm, one stream), members marked."""
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(
        {
            "solver": [r["solver"] for r in rows],
            "setting": [r["point"] or "preset high" for r in rows],
            "ns/QP": [r["ns_per_qp"]["median"] for r in rows],
            "worst": [r["worst_x_error"] for r in rows],
            "p99": [r["p99_x_error"] for r in rows],
            "QPs": [r["problems"] for r in rows],
        }
    )
    df["on front"] = pareto(df["ns/QP"].to_numpy(), df["worst"].to_numpy())
    df = df.sort_values("ns/QP").reset_index(drop=True)
    return df


def _formatted(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    for col in out.columns:
        if out[col].dtype.kind == "f":
            out[col] = [_g(v) for v in out[col]]
    return out


def _targets_data() -> dict[str, float]:
    from rmpbench.data import data_dir, read_toml

    return dict(read_toml(data_dir("solvers") / "run" / "bench.toml").get("targets", {}))


def targets(result: dict[str, Any], limits: dict[str, float] | None = None) -> pd.DataFrame:
    """The project's speed and accuracy targets (``limits``: solvers/run/bench.toml's
    [targets]), checked against this run's figures (same run, same machine, compiled tier
    unless stated)."""
    lim = _targets_data() if limits is None else limits
    first = result["streams"][0]["name"]
    rows = []

    def stream_row(solver, stream=first, tier=Tier.COMPILED, start="warm"):
        for r in result["stream_rows"]:
            if (r["stream"], r["solver"], r["tier"], r["start"]) == (stream, solver, tier, start):
                return r
        return None

    def loop_ns(solver, tier=Tier.COMPILED):
        for r in result["loop_rows"]:
            if (r["scenario"], r["solver"], r["tier"]) == (first, solver, tier):
                return r["ns_per_step"]["median"]
        return None

    def add(target, measured, limit, met):
        rows.append(target_row(target, measured, limit, met))

    loop, qp = loop_ns("daqp-compiled"), stream_row("daqp-compiled")
    if loop is not None and qp is not None and "daqp_loop_overhead_ns" in lim:
        limit = qp["ns_per_qp"]["median"] + lim["daqp_loop_overhead_ns"]
        target = f"daqp-compiled closed loop ≤ its warm ns/QP + {lim['daqp_loop_overhead_ns']:g} ns"
        add(target, f"{loop:.0f} ns/step", f"{limit:.0f} ns", loop <= limit)
    fixed = result["fixed_cost_ns"]["median"]
    if "fixed_cost_ns" in lim:
        f_lim = lim["fixed_cost_ns"]
        target = f"fixed cost of a step (no solver) ≤ {f_lim:g} ns"
        add(target, f"{fixed:.0f} ns", f"{f_lim:g} ns", fixed <= f_lim)
    e47 = next((r for r in result["ns_per_iteration"] if r["method"] == "E47"), None)
    if e47 and "e47_ns_per_iteration" in lim:
        v, e_lim = e47["ns_per_iteration"], lim["e47_ns_per_iteration"]
        add(f"E47 ≤ {e_lim:g} ns per iteration (n = 6)", f"{v:.0f} ns", f"{e_lim:g} ns", v <= e_lim)
    for solver, peer in (("osqp-compiled", "osqp"), ("quadprog-compiled", "quadprog")):
        fast, slow = loop_ns(solver), loop_ns(peer, Tier.PYTHON_API)
        if fast and slow and "compiled_speedup" in lim:
            x = lim["compiled_speedup"]
            target = f"{solver} ≥ {x:g}× faster per step than {peer} (python-api)"
            add(target, f"{slow / fast:.1f}×", f"{x:g}×", slow / fast >= x)
    rows += _structured_targets(result, lim, stream_row, loop_ns)
    rows += abi_targets(result.get("abi"), lim)
    return pd.DataFrame(rows)


def _structured_targets(result, lim, stream_row, loop_ns) -> list[dict]:
    """dual-newton against daqp-compiled, in the same run: warm ns/QP on every stream, the
    closed loop on the first, and its worst error."""
    out = []
    for s in result["streams"]:
        mine, daqp = stream_row("dual-newton", s["name"]), stream_row("daqp-compiled", s["name"])
        if mine is None or daqp is None:
            continue
        if "structured_qp_ratio" in lim:
            r = mine["ns_per_qp"]["median"] / daqp["ns_per_qp"]["median"]
            x = lim["structured_qp_ratio"]
            target = f"dual-newton warm ns/QP ≤ {x:g}× daqp-compiled's ({s['name']})"
            out.append(target_row(target, f"{r:.2f}×", f"{x:g}×", r <= x))
        if "structured_worst_error" in lim:
            e, x = mine["worst_x_error"], lim["structured_worst_error"]
            target = f"dual-newton worst ‖x − x*‖∞ ≤ {x:g} ({s['name']})"
            out.append(target_row(target, f"{e:.1e}", f"{x:g}", e <= x))
    mine, daqp = loop_ns("dual-newton"), loop_ns("daqp-compiled")
    if mine and daqp and "structured_loop_ratio" in lim:
        r, x = mine / daqp, lim["structured_loop_ratio"]
        target = f"dual-newton closed loop ≤ {x:g}× daqp-compiled's"
        out.append(target_row(target, f"{r:.2f}×", f"{x:g}×", r <= x))
    return out


def scaling_table(result: dict[str, Any]) -> pd.DataFrame:
    """µs per step per n (mean iterations; failed steps flagged) and the fitted exponent."""
    rows = result["scaling"]
    sizes = sorted({r["n"] for r in rows})
    out = []
    for name in dict.fromkeys(r["solver"] for r in rows):
        mine = {r["n"]: r for r in rows if r["solver"] == name}
        line = {"solver": name, "tier": next(iter(mine.values()))["tier"]}
        for n in sizes:
            r = mine.get(n, {})
            cell = "–" if not r.get("us_per_step") else _g(r["us_per_step"])
            if r.get("iterations_mean") is not None:
                cell += f" ({r['iterations_mean']:.0f} it)"
            if r.get("failed_steps"):
                cell += f" **{r['failed_steps']} failed**"
            line[f"n = {n}"] = cell
        line["exponent"] = _g(result["scaling_exponents"].get(name))
        out.append(line)
    return pd.DataFrame(out)


def render_bench(result: dict[str, Any]) -> str:
    """bench.md as a string: the header, the targets, per stream its QP and loop tables,
    the fixed cost, ns per iteration, the batch, scaling and start-up."""
    parts = [*_bench_header(result), "## Targets\n", _md(targets(result))]
    for s in result["streams"]:
        parts += [
            f"## Stream `{s['name']}`: per-QP solve\n",
            _md(stream_table(result["stream_rows"], s["name"])),
            f"### `{s['name']}`: closed loop\n",
            _md(
                loop_table(
                    result["loop_rows"],
                    s["name"],
                    stream_accuracy(result["stream_rows"], s["name"]),
                )
            ),
        ]
    parts += _bench_front(result)
    parts += abi_section(result.get("abi"))
    parts += [*_bench_kernels(result), *_bench_scaling(result), *_bench_startup(result["jit"])]
    return "\n".join(parts) + "\n"


def _bench_header(result: dict[str, Any]) -> list[str]:
    env = result["environment"]
    streams = ", ".join(
        f"{s['name']} ({s['problems']} QPs, τ = {s['tau']:g} s)" for s in result["streams"]
    )
    return [
        "# rmpbench bench\n",
        f"{env['date']}; {env['cpu']} ({env['cores']} cores); Python {env['python']}; numba "
        f"{env['packages'].get('numba')}; qpsolvers {env['packages'].get('qpsolvers')}. "
        f"Preset `{result['preset']}`; streams: {streams}. Medians after a warm-up pass; "
        f"{result['repeats']} repeats of each closed loop. The `QPs` and `steps` columns say "
        "how much was measured: python-api solvers run on the first QPs and steps of each "
        "stream, and a compiled solver slower than 1 ms per QP in its warm-up (M3) on the "
        "first 2000, with one closed-loop repeat.\n",
        "Every time is labelled with its tier: **compiled** (no Python per solve: each QP timed "
        "inside the compiled pass, each loop run whole in compiled code), **python-api** (one "
        "call per QP or step through qpsolvers or `rmpbench.solve`), **solver-internal** (the "
        "solver's own clock in the python-api runs). Ratios (× fastest in tier) never cross "
        f"tiers, and rank only solvers with ≥ {SHARE:.0%} of their answers within the preset's "
        "success_tol of the verified optimum (`within tol`); the others follow, not ranked.\n",
        *_resumed(result.get("kept_phases")),
    ]


def _resumed(kept: list[str] | None) -> list[str]:
    """The phases a resumed bench kept from its interrupted run (none: nothing to say)."""
    if not kept:
        return []
    return [
        f"Resumed: {', '.join(f'`{k}`' for k in kept)} come from the interrupted bench it "
        "resumed (same sources, machine, package versions, settings and solvers; its "
        "environment line above is the resumed run's).\n"
    ]


def _bench_front(result: dict[str, Any]) -> list[str]:
    """The compiled tier's time–accuracy front on the first stream."""
    table = front_table(result.get("front_rows", []))
    if table.empty:
        return []
    stream = result["streams"][0]["name"]
    members = table[table["on front"]].drop(columns="on front")
    return [
        f"## Time–accuracy front (compiled tier, stream `{stream}`, warm)\n",
        "Each compiled solver at several accuracies (the PLPE methods at each tol, the others "
        "at each preset): median ns per QP against the worst and the p99 ‖x − x*‖∞ over the "
        "stream. On the front: no other point is at least as fast and at least as accurate "
        "(errors below 1e-14 count as exact).\n\n![front](front.png)\n",
        "Members:\n",
        _md(_formatted(members)),
        "Every point:\n",
        _md(_formatted(table)),
    ]


def _bench_kernels(result: dict[str, Any]) -> list[str]:
    """The fixed cost of a step, ns per PLPE iteration and the batch rate."""
    fc = result["fixed_cost_ns"]
    batch = pd.DataFrame(
        [
            {
                "solver": b["solver"],
                "threads": b["threads"],
                "problems/s": _g(b["problems_per_s"]["median"]),
                "solved": _g(b["solved"]),
            }
            for b in result["batch"]
        ]
    )
    return [
        "## Fixed cost of a step\n",
        f"Closed loop with the null kernel (FK, Jacobian, QP data and integration, no solver; "
        f"compiled tier): {fc['median']:.0f} ns per step [{fc['min']:.0f}, {fc['max']:.0f}] "
        f"over {fc['steps']} steps.\n",
        "## PLPE methods: ns per iteration (compiled tier)\n",
        _md(_formatted(pd.DataFrame(result["ns_per_iteration"]))),
        "Cold solves one after another on one thread, minus a pass that stops after the "
        "first residual (factorisation and set-up), divided by the iterations done.\n",
        "## Batch: cold solves on every thread (compiled tier)\n",
        _md(batch),
    ]


def _bench_scaling(result: dict[str, Any]) -> list[str]:
    return [
        "## Scaling (planar n-link arm, circle)\n",
        _md(scaling_table(result)),
        "µs per closed-loop step (mean iterations per step), each solver in its own tier; "
        "**failed**: steps not solved (the loop then holds still; the exponent is fitted "
        "over the sizes without failures); – = not run.\n\n![scaling](scaling.png)\n",
    ]


def _bench_startup(jit: dict[str, Any]) -> list[str]:
    """Start-up of a fresh process, from an empty numba cache and from a filled one."""
    first, cached = jit["first_run"], jit["cached_run"]
    failed = [f"{k}: {jit[k]['error']}" for k in ("first_run", "cached_run") if "error" in jit[k]]
    if failed:
        return ["## Start-up (fresh processes)\n", f"Not measured: {'; '.join(failed)}.\n"]
    cpu = first.get("first_track_cpu_s", {})  # older bench.json: wall seconds only
    lines = [
        "## Start-up (fresh processes)\n",
        "| | empty cache [s] | its CPU [s] | filled cache [s] |",
        "|---|---|---|---|",
        f"| process | {first['process_s']:.2f} | | {cached['process_s']:.2f} |",
        f"| import rmpbench | {first['import_s']:.2f} | | {cached['import_s']:.2f} |",
    ]
    for s in jit["solvers"]:
        c = f"{cpu[s]:.1f}" if s in cpu else "–"
        t0, t1 = first["first_track_s"][s], cached["first_track_s"][s]
        lines.append(f"| first closed loop, {s} | {t0:.2f} | {c} | {t1:.2f} |")
    lines.append(
        f"| first solve(E47) | {first['first_solve_E47_s']:.2f} | | "
        f"{cached['first_solve_E47_s']:.2f} |"
    )
    lines.append(
        "\nThe first run compiles the kernels it calls and stores them in numba's cache, one "
        "solver after the other (a solver's row is what its closed loop compiles beyond "
        "the rows above it); the second process loads them. Not measured (a C library "
        f"named on the command line): {', '.join(jit.get('not_measured', [])) or 'none'}.\n"
    )
    return lines


def write_bench(result: dict[str, Any], out: Path) -> Path:
    """Write bench.md and scaling.png under ``out``; return bench.md."""
    plot_scaling(result["scaling"], out / "scaling.png")
    plot_front(front_table(result.get("front_rows", [])), out / "front.png")
    path = out / "bench.md"
    path.write_text(render_bench(result))
    return path
