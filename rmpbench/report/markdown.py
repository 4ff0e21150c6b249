"""report.md and results/*.csv of a run folder, rebuilt from its stored cases."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from rmpbench.plpe.methods import METHODS
from rmpbench.report import figures
from rmpbench.report.paper import PAPER_ERROR_BOUND
from rmpbench.report.tables import (
    cases_frame,
    drift_table,
    paper_comparison,
    solver_internal_latency,
    stream_table,
    timing_table,
    tracking_table,
    xval_table,
)
from rmpbench.results import write_results, xval_steps_table
from rmpbench.runner import load_cases

_DRIFT_PAIRS = [
    ("four_petals_no_drift_criterion", "four_petals"),
    ("five_star_no_drift_criterion", "five_star"),
]


def _md(df: pd.DataFrame, drop=("message",)) -> str:
    if df is None or df.empty:
        return "_(no results)_\n"
    view = df.drop(columns=[c for c in drop if c in df.columns])
    return view.to_markdown(index=False, floatfmt=".3g") + "\n"


def _img(path: Path | None, out: Path, alt: str) -> str:
    return "" if path is None else f"![{alt}]({path.relative_to(out).as_posix()})\n\n"


def summary_table(out: Path) -> pd.DataFrame:
    """One line per scenario × solver × timing tier: time, drift, error, cross-validation
    success. Times compare only within a tier (see the legend)."""
    df = cases_frame(load_cases(out))
    timing, tracking, xval = timing_table(df), tracking_table(df), xval_table(df)
    if timing.empty:
        return pd.DataFrame()
    table = timing[["scenario", "solver", "tier", "median_s", "us_per_step"]].rename(
        columns={"median_s": "time [s]"}
    )
    if not tracking.empty:
        quality = tracking.drop_duplicates(["scenario", "solver"])[
            ["scenario", "solver", "drift_norm", "max_position_error", "iterations_mean"]
        ]
        status = tracking[["scenario", "solver", "tier", "status"]]
        table = table.merge(status, on=["scenario", "solver", "tier"], how="left")
        table = table.merge(quality, on=["scenario", "solver"], how="left")
    if not xval.empty:
        table = table.merge(
            xval[["scenario", "solver", "success_rate"]], on=["scenario", "solver"], how="left"
        )
    return table


def write_report(out: str | Path) -> Path:
    """Write results/*.csv, figures/*.png and report.md under ``out``; return report.md."""
    out = Path(out)
    rows = load_cases(out)
    if not rows:
        raise ValueError(f"out: no finished cases under {out}/cases")
    config = json.loads((out / "config.json").read_text())
    env = json.loads((out / "environment.json").read_text())
    df = cases_frame(rows)
    (out / "results").mkdir(exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    tracking = tracking_table(df)
    internal = solver_internal_latency(df)
    tables = {
        "cases": df.drop(columns=[c for c in ("traceback",) if c in df.columns]),
        "timing": timing_table(df),
        "tracking": tracking,
        "drift": drift_table(df),
        "xval": xval_table(df),
        "streams": stream_table(df),
    }
    write_results(out, {**tables, "xval_steps": xval_steps_table(out)})
    scenarios = list(dict.fromkeys(config["scenarios"]))
    methods = [s for s in METHODS if s in config["track_solvers"]]
    tracked = config["track_solvers"]
    lines = [
        "# rmpbench report\n",
        "Repetitive motion planning QPs (paper eqs. (11)-(13)) solved along closed paths by the "
        "six PLPE methods of Zhang et al. and by off-the-shelf QP solvers; every answer on the "
        "subproblem stream is checked against a KKT-verified reference optimum.\n",
        "## Environment and settings\n",
        f"- date: {env['date']}; CPU: {env['cpu']} ({env['cores']} cores); Python "
        f"{env['python']}; {env['platform']}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in env["packages"].items() if v),
        f"- preset: `{config['preset']}`; repeats: {config['repeats']} per PLPE method, "
        f"{config['backend_repeats']} per off-the-shelf solver; cross-validation on every "
        f"{config['xval_stride']}-th QP of each stream; case time limit "
        f"{config['case_time_limit']:g} s"
        + (f"; control step τ = {config['tau']:g} s (quick)" if config.get("tau") else ""),
        f"- solvers in closed loop: {', '.join(tracked)}; on the stream only: "
        f"{', '.join(s for s in config['solvers'] if s not in tracked) or 'none'}",
        "- shifted geometric mean of solve time: shift "
        f"{config['sgm_shift'] * 1e6:g} µs, a problem not passed is charged "
        f"{config['sgm_fail_time']:g} s (qpbenchmark's convention); `sgm_ratio` is relative "
        "to the best solver of the scenario.",
    ]
    if config.get("jobs", 1) > 1 or config.get("scheduler"):
        where = config.get("scheduler") or f"{config['jobs']} local worker processes"
        lines.append(
            f"- ran on {where}: timed cases one at a time per host (the `timing` worker), "
            "untimed work beside them"
        )
    lines += [
        "",
        "## Summary\n",
        _md(summary_table(out)),
        "## What the tables mean\n",
        _LEGEND,
        "## Subproblem streams\n",
        _md(tables["streams"]),
    ]
    lines.append(_img(figures.fig_paths(out, scenarios, methods + tracked), out, "paths"))
    pairs = [p for p in _DRIFT_PAIRS if p[0] in scenarios and p[1] in scenarios]
    if pairs and methods:
        lines += [
            "## The drift-free criterion (Fig. 2)\n",
            _img(figures.fig_drift_criterion(out, pairs, methods[0]), out, "drift"),
        ]
    for sc in scenarios:
        sel = {
            k: v[v.scenario == sc] if "scenario" in v else v
            for k, v in tables.items()
            if k in ("timing", "tracking", "drift", "xval")
        }
        lines += [
            f"## Scenario `{sc}`\n",
            "### Compute time per trajectory (Tables II, V)\n",
            _md(sel["timing"].drop(columns="scenario")),
            "### Tracking: drift, error, iterations, per-step latency\n",
            _md(sel["tracking"].drop(columns="scenario")),
            "### Joint drift θ(T) − θ(0) [rad] (Tables III, IV)\n",
            _md(sel["drift"].drop(columns="scenario")),
            "### Cross-validation against the verified optimum\n",
            _md(sel["xval"].drop(columns="scenario")),
        ]
        if methods:
            lines.append(_img(figures.fig_joints(out, sc, methods[0]), out, "joints"))
        lines.append(
            _img(
                figures.fig_errors(out, sc, methods + [s for s in tracked if s not in methods]),
                out,
                "errors",
            )
        )
        latency = pd.concat([tracking, internal], ignore_index=True)
        lines.append(_img(figures.fig_solve_time(out, sc, latency), out, "time"))
        failures = (
            sel["tracking"][sel["tracking"].status != "ok"]
            if not sel["tracking"].empty
            else sel["tracking"]
        )
        if not failures.empty:
            lines.append("Closed-loop cases not clean:\n")
            for _, r in failures.iterrows():
                lines.append(f"- `{r.solver}`: {r.status}: {r.message}")
            lines.append("")
    lines += ["## Paper vs rmpbench\n", _PAPER_NOTE]
    for sc, table in paper_comparison(df).items():
        if sc in scenarios:
            bound = PAPER_ERROR_BOUND[sc]
            lines += [f"### `{sc}` (paper's error bound: {bound:g} m)\n", _md(table)]
    if (out / "analysis" / "meta.json").is_file():
        from rmpbench.analysis import analysis_section

        lines += [
            analysis_section(out / "analysis", heading="##")
            .replace("](convergence_", "](analysis/convergence_")
            .replace("](drift_vs_lambda", "](analysis/drift_vs_lambda")
        ]
    errors = df[df.status == "error"] if "status" in df else df.iloc[0:0]
    if not errors.empty:
        lines += ["## Cases that raised\n"]
        lines += [f"- `{r.key}`: {r.message}" for _, r in errors.iterrows()]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


_LEGEND = """\
- **tier**: how a time was measured, and the only times it may be compared with.
  `compiled`: the whole closed loop (FK, Jacobian, scheme, solve, integration) in compiled
  code with no Python per step: the six PLPE methods and the compiled-tier adapters that call
  an off-the-shelf solver's C interface (`daqp-compiled`, `osqp-compiled`, `quadprog-compiled`).
  `python-api`: one `solve_qp` call per step from a Python loop (qpsolvers, cvxpy, the native
  adapters, and the six methods through `rmpbench.solve`), so the time includes Python.
  `solver-internal`: the sum of the solver's own solve-time clock over the steps of the
  python-api run, where the solver keeps one. A ranking never mixes tiers.
- **time [s]**: time of one whole closed-loop trajectory in its tier (median over the
  repeats), as in the paper's Tables II and V; **us_per_step**: the same per control step.
- **drift_norm**: ‖θ(T) − θ(0)‖₂ [rad] (Tables III, IV). **max_position_error**: max over t of
  ‖r_d(t) − f(θ(t))‖₂ [m] (Figs. 4, 6). **iterations_mean/max**: per control step, warm-started
  from the previous step. **us_p50/us_p99/us_max**: per-step solve latency [µs] in the tier.
- **status** `ok`: every step solved; `failed`: some step was not solved (it then holds still,
  θ̇ = 0, and the count is in failed_steps); `time_limit`: stopped at the case time limit.
- **Cross-validation**: each solver on the identical QPs along the reference trajectory (the
  loop driven by the verified optimum), warm-started from its previous answer. success_rate:
  share with status solved and ‖x − x*‖∞ ≤ the preset's success_tol; x_error: ‖x − x*‖∞
  [rad/s]; violation: worst ‖Jx − ṙ‖∞ or bound violation; time_us_median: per-QP solve time
  in the row's tier (compiled: the kernel alone; python-api: the whole call);
  internal_us_median: the solver's own clock; sgm_ratio: shifted geometric mean of the time
  relative to the best solver of the same scenario and tier.
"""

_PAPER_NOTE = """\
The paper's numbers are typed in from its Tables II-V (MATLAB, 5 runs); rmpbench's come from
this run. Compute times are not comparable in absolute terms (different machine, language and
implementation); the rankings are. The paper does not state its integration scheme or its
warm-start rule; rmpbench integrates θ_{k+1} = θ_k + τθ̇_k and warm-starts each step from the
previous one.
"""
