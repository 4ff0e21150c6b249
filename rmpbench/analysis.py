"""``rmpbench analyze``: the paper's claims, checked with data.

- Convergence of each method on representative subproblems of each scenario, cold and warm
  started: ‖e(U_k)‖ against k, iterations to 1e-3, 1e-6 and 1e-9, the empirical linear rate.
- Theorem 3 (eq. (28)): ‖U_{k+1} − U*‖²_G ≤ ‖U_k − U*‖²_G − ρ‖e(U_k)‖², G = I + (Mᵀ)⁻¹,
  checked at every iteration of an independent dense iteration (the paper's formulas with
  numpy), with the smallest eigenvalue of G's symmetric part (G is not symmetric, and when
  that eigenvalue is not positive the G-"norm" is not a norm).
- The drift-free criterion: drift against λ, and its cost in position error and effort.
- Accuracy and step size: drift and position error against tol, τ and κ.
- Constraint-active scenarios: which methods still match the reference, how their
  iterations grow, and whether any trajectory violates a joint or velocity limit.

How much of each study runs is an :class:`AnalysisPlan` (solvers/run/analysis.toml, in
full and with ``--quick``). Results go to ``analysis/`` in the output folder (CSV, PNG,
analysis.md); a run folder that holds them gets the analysis section in its report.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from rmpbench.data import Key, check_table, check_tables, data_dir, read_toml
from rmpbench.plpe.form import dense_rule, plpe_form
from rmpbench.plpe.methods import METHODS
from rmpbench.presets import load_preset
from rmpbench.quick import quick_scenario
from rmpbench.reference import reference_qp
from rmpbench.registry import available_solvers, solve_qp
from rmpbench.scenario import load_scenario
from rmpbench.stream import SubproblemStream, solve_along, subproblems
from rmpbench.sweep import SweepSpec, sweep_frame
from rmpbench.tracking import track
from rmpbench.words import CaseStatus

#: Error levels ‖e(U)‖ at which the convergence table counts iterations.
LEVELS = (1e-3, 1e-6, 1e-9)


@dataclass(frozen=True)
class AnalysisPlan:
    """How much of each study :func:`run_analysis` runs (a table of
    solvers/run/analysis.toml; the file's comments give the units)."""

    representative_steps: int
    convergence_iterations: int
    theorem3_iterations: int
    paper_paths: tuple[str, ...]
    lambdas: tuple[float, ...]
    accuracy_tols: tuple[float, ...]
    accuracy_taus: tuple[float, ...]
    accuracy_kappas: tuple[float, ...]
    stress_solvers: tuple[str, ...]
    stress_stride: int
    m3_repeats: int
    m3_methods: tuple[str, ...]
    structured_streams: tuple[str, ...]
    efficiency_repeats: int


def _scenario_names() -> list[str]:
    from rmpbench.scenario import available_scenarios

    return available_scenarios()


_COUNT = Key(int, 1)
_NAMES = Key(list, item=str, choices=_scenario_names)
#: What each key of a table of solvers/run/analysis.toml admits (λ, κ ≥ 0; tol, τ [s] > 0).
_PLAN_KEYS = {
    "representative_steps": _COUNT,
    "convergence_iterations": _COUNT,
    "theorem3_iterations": _COUNT,
    "paper_paths": _NAMES,
    "lambdas": Key(list, 0.0, item=float),
    "accuracy_tols": Key(list, 0.0, open_low=True, item=float),
    "accuracy_taus": Key(list, 0.0, open_low=True, item=float, unit="s"),
    "accuracy_kappas": Key(list, 0.0, item=float),
    "stress_solvers": Key(list, item=str),
    "stress_stride": _COUNT,
    "m3_repeats": _COUNT,
    "m3_methods": Key(list, item=str),
    "structured_streams": _NAMES,
    "efficiency_repeats": _COUNT,
}


def analysis_plan(quick: bool = False) -> AnalysisPlan:
    """The ``[full]`` or ``[quick]`` table of solvers/run/analysis.toml.

    Raises:
        ConfigError: the table lacks a key or has one it should not, or a value is out of
            range (named with the file, the key and the value).
    """
    path = data_dir("solvers") / "run" / "analysis.toml"
    table = "quick" if quick else "full"
    raw = read_toml(path)
    check_tables(str(path), raw, ("full", "quick"))
    plan = check_table(str(path), table, raw.get(table, {}), _PLAN_KEYS, required=_PLAN_KEYS)
    return AnalysisPlan(**{k: tuple(v) if isinstance(v, list) else v for k, v in plan.items()})


def representative(stream: SubproblemStream, count: int = 3) -> list[int]:
    """Steps to study: spread over the path, preferring ones with an active bound."""
    K = len(stream)
    active = np.flatnonzero(np.any(stream.active, axis=1))
    pool = active if active.size >= count else np.arange(1, K)
    picks = pool[np.linspace(0, pool.size - 1, count + 2).astype(int)[1:-1]]
    return sorted({int(k) for k in picks if k >= 1})


def convergence(stream: SubproblemStream, steps: list[int], max_iter: int) -> pd.DataFrame:
    """‖e(U_k)‖₂ traces of every method, cold (U⁰ = 0) and warm (U⁰ = the previous step's
    optimum, what a closed loop starts from). One row per (step, method, start)."""
    cfg = dict(load_preset("high").plpe, tol=1e-12, max_iter=max_iter)
    rows = []
    for k in steps:
        qp = stream.qp(k)
        warm = np.concatenate([stream.x_ref[k - 1], stream.dual_ref[k - 1]])
        for method in METHODS:
            for start, U0 in (("cold", None), ("warm", warm)):
                trace = np.full(max_iter + 1, np.nan)
                sol = solve_qp(method, qp, preset="high", warm_start=U0, **dict(cfg, trace=trace))
                used = trace[np.isfinite(trace)]
                row: dict[str, Any] = {
                    "step": k,
                    "method": method,
                    "start": start,
                    "status": sol.status,
                    "iterations": sol.iterations,
                    "trace": used,
                }
                for level in LEVELS:
                    hit = np.flatnonzero(used <= level)
                    row[f"iters_to_{level:.0e}"] = int(hit[0]) if hit.size else None
                row["linear_rate"] = linear_rate(used)
                rows.append(row)
    return pd.DataFrame(rows)


def linear_rate(trace: np.ndarray) -> float | None:
    """Geometric-mean contraction of ‖e‖ per iteration between 1e-3 and 1e-9 (or the end)."""
    if trace.size < 3:
        return None
    hi = np.flatnonzero(trace <= 1e-3)
    if hi.size == 0:
        a, b = trace.size // 2, trace.size - 1
    else:
        a = int(hi[0])
        lo = np.flatnonzero(trace <= 1e-9)
        b = int(lo[0]) if lo.size else trace.size - 1
    if b - a < 2 or not (trace[a] > 0 and trace[b] > 0):
        return None
    return float((trace[b] / trace[a]) ** (1.0 / (b - a)))


def theorem3(stream: SubproblemStream, steps: list[int], iterations: int) -> pd.DataFrame:
    """Check eq. (28) at every iteration of the dense, literal iteration of each method."""
    rows = []
    for k in steps:
        qp = stream.qp(k)
        ref = reference_qp(qp)
        form = plpe_form(qp)
        N = form.M.shape[0]
        G = np.eye(N) + np.linalg.inv(form.M.T)
        sym_min = float(np.min(np.linalg.eigvalsh(0.5 * (G + G.T))))
        Ustar = ref.U
        for method in METHODS:
            U = np.zeros(N)
            held = total = 0
            worst = 0.0
            for _ in range(iterations):
                e = form.error(U)
                ee = float(e @ e)
                if ee <= 1e-24:
                    break
                d, rho = dense_rule(method, form, e)
                U_next = U - rho * d
                v0, v1 = U - Ustar, U_next - Ustar
                lhs = float(v1 @ G @ v1)
                rhs = float(v0 @ G @ v0) - rho * ee
                scale = max(1.0, abs(float(v0 @ G @ v0)))
                total += 1
                if lhs <= rhs + 1e-12 * scale:
                    held += 1
                else:
                    worst = max(worst, (lhs - rhs) / scale)
                U = U_next
            rows.append(
                {
                    "step": k,
                    "method": method,
                    "iterations_checked": total,
                    "share_holding": held / total if total else float("nan"),
                    "worst_relative_violation": worst,
                    "G_sym_min_eigenvalue": sym_min,
                }
            )
    return pd.DataFrame(rows)


def _swept(spec: SweepSpec) -> pd.DataFrame:
    """The sweep's table, run in this process; a case that raised is an error here."""
    table = sweep_frame(spec)
    bad = table[table.status == CaseStatus.ERROR]
    if not bad.empty:
        raise RuntimeError(f"sweep case {bad.key.iloc[0]}: {bad.message.iloc[0]}")
    return table


def drift_vs_lambda(paths, lambdas, tau: float | None) -> pd.DataFrame:
    """Drift, max position error and solve effort against λ (E47, presets paper and high):
    a sweep (:mod:`rmpbench.sweep`) over λ and the preset."""
    grid: dict[str, list] = {} if tau is None else {"tau": [tau]}
    grid.update({"lam": list(lambdas), "preset": ["paper", "high"]})
    t = _swept(SweepSpec(scenarios=list(paths), solvers=["E47"], grid=grid))
    return pd.DataFrame(
        {
            "scenario": t.scenario,
            "lambda": t.lam,
            "preset": t.preset,
            "drift_norm": t.drift_norm,
            "max_position_error": t.max_position_error,
            "iterations_mean": t.iterations_mean,
            "time_s": t.total_time,
            "failed_steps": t.failed_steps,
        }
    )


def accuracy_vs_settings(paths, tols, taus, kappas) -> pd.DataFrame:
    """Drift and max position error of E47 against its tolerance, τ and κ: a sweep
    (:mod:`rmpbench.sweep`) over tol, τ and κ at preset high."""
    grid = {"tol": list(tols), "tau": list(taus), "kappa": list(kappas)}
    t = _swept(SweepSpec(scenarios=list(paths), solvers=["E47"], grid=grid, preset="high"))
    return pd.DataFrame(
        {
            "scenario": t.scenario,
            "tol": t.tol,
            "tau_ms": 1e3 * t.tau,
            "kappa": t.kappa,
            "drift_norm": t.drift_norm,
            "max_position_error": t.max_position_error,
            "iterations_mean": t.iterations_mean,
            "failed_steps": t.failed_steps,
        }
    )


def stress(names, solvers, preset: str, tau: float | None, stride: int) -> pd.DataFrame:
    """Per stress scenario and solver: share of the stream matching the reference, iterations
    in closed loop, and the worst joint- and velocity-limit violation of the trajectory."""
    rows = []
    for name in names:
        sc = load_scenario(name, **({} if tau is None else {"tau": tau}))
        stream = subproblems(sc, stride=stride)
        for solver in solvers:
            along = solve_along(stream, solver, preset, warm=True)
            m = track(sc, solver, preset=preset).metrics()
            rows.append(
                {
                    "scenario": name,
                    "solver": solver,
                    "preset": preset,
                    "active_fraction": stream.active_fraction,
                    "stream_match_rate": float(np.mean(along.passed)),
                    "iterations_mean": m["iterations_mean"],
                    "iterations_max": m["iterations_max"],
                    "failed_steps": m["failed_steps"],
                    "joint_limit_violation": m["joint_limit_violation"],
                    "velocity_limit_violation": m["velocity_limit_violation"],
                }
            )
    return pd.DataFrame(rows)


def efficiency(name: str = "four_petals", tau: float | None = None, repeats: int = 3):
    """The paper's efficiency claim (E47 the fastest of its methods) set against DAQP called
    from compiled code, like for like (compiled tier, preset high, one process), and where
    E47's time per step goes: the fixed cost of a step (the null kernel), E47's set-up per
    QP (factorisation and the first residual), and iterations × ns per iteration.

    Returns one row per quantity with a column per solver (NaN where it does not apply).
    """
    from rmpbench.bench import bench_loop, bench_stream, fixed_cost, ns_per_iteration
    from rmpbench.words import Tier

    COMPILED = Tier.COMPILED

    sc = load_scenario(name, **({} if tau is None else {"tau": tau}))
    stream = subproblems(sc)
    solvers = [s for s in ("E47", "daqp-compiled", "dual-newton") if s in available_solvers()]
    fixed = fixed_cost(sc, repeats)["median"]
    per = ns_per_iteration(stream, "E47", repeats, sample=10)
    rows = {
        "closed-loop ns per step": {},
        "ns per QP along the stream (warm)": {},
        "iterations per QP (warm)": {},
        "fixed cost of a step, no solver [ns]": {},
    }
    for solver in solvers:
        loop = bench_loop(sc, solver, tier=COMPILED, repeats=repeats)
        along = bench_stream(stream, solver, warm=True, tier=COMPILED)
        rows["closed-loop ns per step"][solver] = loop["ns_per_step"]["median"]
        rows["ns per QP along the stream (warm)"][solver] = along["ns_per_qp"]["median"]
        rows["iterations per QP (warm)"][solver] = along["iterations_mean"]
        rows["fixed cost of a step, no solver [ns]"][solver] = fixed
    rows["ns per iteration (cold solves)"] = {"E47": per["ns_per_iteration"]}
    rows["set-up per QP: factorisation, first residual [ns]"] = {"E47": per["ns_setup_per_qp"]}
    iters = rows["iterations per QP (warm)"].get("E47", float("nan"))
    rows["E47: set-up + iterations × ns per iteration [ns]"] = {
        "E47": per["ns_setup_per_qp"] + iters * per["ns_per_iteration"]
    }
    table = pd.DataFrame(rows).T.reindex(columns=solvers)
    table.index.name = "quantity"
    return table.reset_index()


def _scenario(name: str, quick: bool):
    sc = load_scenario(name)
    return quick_scenario(sc) if quick else sc


def run_analysis(
    scenarios: list[str],
    *,
    quick: bool = False,
    plan: AnalysisPlan | None = None,
    progress=print,
) -> dict[str, Any]:
    """Run every study on ``scenarios``, as much of each as ``plan`` says (default: the
    full or ``quick`` plan of solvers/run/analysis.toml): the tables (DataFrames;
    ``convergence`` keeps each trace), the exact counterexample to Theorem 3 and what was
    run (``meta``); see :func:`rmpbench.report.analysis.write_analysis` for the files."""
    from rmpbench.fidelity import m3_readings, theorem3_counterexample

    plan = plan or analysis_plan(quick)
    paths = list(plan.paper_paths)
    tau = quick_scenario(load_scenario(paths[0])).tau if quick else None
    conv_rows, thm_rows = [], []
    for name in scenarios:
        progress(f"convergence and Theorem 3: {name}")
        stream = subproblems(_scenario(name, quick))
        steps = representative(stream, plan.representative_steps)
        conv = convergence(stream, steps, plan.convergence_iterations)
        conv.insert(0, "scenario", name)
        conv_rows.append(conv)
        thm = theorem3(stream, steps, plan.theorem3_iterations)
        thm.insert(0, "scenario", name)
        thm_rows.append(thm)
    progress("drift against lambda")
    lam = drift_vs_lambda(paths, plan.lambdas, tau)
    progress("accuracy against tol, tau, kappa")
    acc = accuracy_vs_settings(paths, plan.accuracy_tols, plan.accuracy_taus, plan.accuracy_kappas)
    progress("constraint-active scenarios")
    stressed = [n for n in scenarios if n not in paths and "no_drift" not in n]
    st = stress([paths[0], *stressed], list(plan.stress_solvers), "paper", tau, plan.stress_stride)
    progress("Theorem 3's smallest counterexample (exact arithmetic)")
    example = theorem3_counterexample()
    progress("M3's readings on the paper's paths (preset paper)")
    m3 = m3_readings(
        quick, repeats=plan.m3_repeats, presets=("paper",), paths=paths, methods=plan.m3_methods
    )
    progress("the structured floor: dual-newton's Newton steps on the bench's streams")
    from rmpbench.bench.structured import structured_study

    streams = {n: subproblems(_scenario(n, quick)) for n in plan.structured_streams}
    floor = structured_study(streams)
    progress("efficiency: E47 against DAQP, compiled tier")
    tables = {
        "efficiency": efficiency(paths[0], tau=tau, repeats=plan.efficiency_repeats),
        "structured": floor,
        "m3_readings": m3,
        "convergence": pd.concat(conv_rows, ignore_index=True),
        "theorem3": pd.concat(thm_rows, ignore_index=True),
        "drift_vs_lambda": lam,
        "accuracy": acc,
        "stress": st,
    }
    meta = {"scenarios": scenarios, "quick": quick, "tau": tau}
    return {"tables": tables, "counterexample": example, "meta": meta}
