"""report.md and results/*.csv of a run folder, rebuilt from its stored cases."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import pandas as pd

from rmpbench.grid import Point
from rmpbench.paper import PAPER_ERROR_BOUND
from rmpbench.plpe.methods import METHODS
from rmpbench.report import figures
from rmpbench.report.front import fig_fronts
from rmpbench.report.html import write_html
from rmpbench.report.overview import front_table, legend, ranking_table, sentences
from rmpbench.report.timeline import markdown as timeline_section
from rmpbench.results import Results, load, write_results, xval_steps_table
from rmpbench.tables import paper_comparison
from rmpbench.text import md_code, md_text, strip_control
from rmpbench.timeline import store_report_seconds, timeline
from rmpbench.verdict import Verdict, main_set_rows, verdict
from rmpbench.words import TIER_LEGEND, TIERS, CaseStatus

_DRIFT_PAIRS = [
    ("four_petals_no_drift_criterion", "four_petals"),
    ("five_star_no_drift_criterion", "five_star"),
]


def _md(df: pd.DataFrame, drop=("message",)) -> str:
    if df is None or df.empty:
        return "_(no results)_\n"
    view = df.drop(columns=[c for c in drop if c in df.columns])
    view = view.rename(columns=lambda c: md_text(str(c)))
    for col in view.columns:
        if not pd.api.types.is_numeric_dtype(view[col]):
            view[col] = view[col].map(lambda v: md_text(v) if isinstance(v, str) else v)
    return view.to_markdown(index=False, floatfmt=".3g") + "\n"


def _img(path: Path | None, out: Path, alt: str) -> str:
    """An image link to ``path`` (percent-encoded: a scenario's name may hold any
    character)."""
    return "" if path is None else f"![{alt}]({quote(path.relative_to(out).as_posix())})\n\n"


def summary_table(run: Results) -> pd.DataFrame:
    """One line per scenario × solver × timing tier of the run's own settings: time,
    drift, error, cross-validation success. Times compare only within a tier."""
    timing = main_set_rows(run["timing"])
    tracking, xval = main_set_rows(run["tracking"]), main_set_rows(run["xval"])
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


class RunData(Results):
    """A run's results with what the report needs beside the tables."""

    @property
    def out(self) -> Path:
        return self.folder

    @property
    def env(self) -> dict:
        return self.environment

    @property
    def df(self) -> pd.DataFrame:
        return self.tables["cases"]

    @property
    def methods(self) -> list[str]:
        return [s for s in METHODS if s in self.tracked]

    @property
    def paper_point(self) -> str:
        """The grid point of the run's cases at preset "paper" ("" when that is the run's)."""
        return Point.of(preset="paper").without("preset", self.config.get("preset")).label


def report_data(out: Path) -> RunData:
    """The stored cases of a run folder as tables (ValueError when it holds none)."""
    r = load(out)
    return RunData(r.folder, r.config, r.environment, r.tables)


@dataclass(frozen=True)
class Written:
    """What :func:`write_report` wrote: report.md's path and the verdict it states."""

    path: Path
    verdict: Verdict


def write_report(out: str | Path) -> Written:
    """Write results/*.csv, figures/*.png, report.md and report.html under ``out``.

    Returns report.md's path and the verdict it states (:class:`Written`). The report opens
    with the verdict per tier and the time–accuracy front, then the rankings (per tier: who
    wins where, at accuracy), the settings, the legend, the streams, the paper's figures and
    tables beside this run's, the analysis when there is one, and an appendix with the
    per-scenario tables, and ends with where the run's time went (its own writing too, in
    :data:`rmpbench.timeline.REPORT_FILE`)."""
    start = time.perf_counter()
    out = Path(out)
    run = report_data(out)
    _strip_messages(run.tables)
    (out / "results").mkdir(exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    tables = {k: v for k, v in run.tables.items() if k != "latency"}
    ov = verdict(run)
    if not ov.front.empty:
        tables["front"] = ov.front
    write_results(out, {**tables, "xval_steps": xval_steps_table(out)})
    sections = [
        _header(run),
        _verdict(run, ov),
        _front(run, ov),
        _overview(run, ov),
        _settings(run),
        "## What the tables mean\n\n" + _LEGEND,
        _streams(run),
        _paper(run),
        _analysis(run),
        _summary(run),
        _appendix(run),
        _errors(run),
    ]
    sections.append(_timeline(run, time.perf_counter() - start))
    path = out / "report.md"
    path.write_text("\n".join(s for s in sections if s) + "\n")
    write_html(path)
    store_report_seconds(out, time.perf_counter() - start)
    return Written(path, ov)


def _timeline(run: RunData, report_seconds: float) -> str:
    """Where the run's time went (the last section), when its cases have task seconds."""
    if "task_seconds" not in run.df or "kind" not in run.df:
        return ""
    return timeline_section(timeline(run.df, report_seconds))


def _strip_messages(tables: dict[str, pd.DataFrame]) -> None:
    """Remove ANSI escapes and control characters from the text columns of ``tables`` (a
    solver's messages), in place: the CSV and Parquet tables, report.md and report.html
    then show the words only."""
    for table in tables.values():
        for col in table.columns:
            if not pd.api.types.is_numeric_dtype(table[col]):
                table[col] = table[col].map(lambda v: strip_control(v) if isinstance(v, str) else v)


def _header(run: RunData) -> str:
    return (
        "# rmpbench report\n\n"
        "Repetitive motion planning QPs (paper eqs. (11)-(13)) solved along closed paths by "
        "the six PLPE methods of Zhang et al. and by off-the-shelf QP solvers; every answer on "
        "the subproblem stream is checked against a KKT-verified reference optimum. "
        f"Preset {md_code(run.config['preset'])}; {run.env['cpu']} ({run.env['cores']} cores), "
        f"{run.env['date'][:10]}.\n"
    )


def _verdict(run: RunData, ov: Verdict) -> str:
    """The verdict per tier, as sentences that state their accuracy."""
    lines = sentences(ov)
    if not lines:
        return "## Verdict\n\n_(no closed-loop results)_\n"
    return "\n".join(["## Verdict\n", *[f"- {line}" for line in lines], ""])


def _front(run: RunData, ov: Verdict) -> str:
    """The time–accuracy front: per tier its figure and its members as a table."""
    if ov.front.empty:
        return ""
    where = ", ".join(md_code(s) for s in ov.front_scenarios)
    paths = fig_fronts(ov.front, ov.families, run.out / "figures")
    members = front_table(ov, run.config.get("preset", ""))
    lines = [
        "## The time–accuracy front\n",
        "Each solver at several accuracies (the PLPE methods at each tol of the run profile, "
        "every other solver at each preset): µs per closed-loop step (shifted geometric mean "
        f"over {where}) against ‖x − x*‖∞ over their streams (worst and p99). A point is on "
        "the front when no other point of its tier is at least as fast and at least as "
        "accurate (errors below 1e-14 count as exact). Choose from the front the fastest "
        "point that is accurate enough for your loop.\n",
    ]
    for tier, path in paths.items():
        lines += [
            f"### Tier `{tier}`\n",
            _img(path, run.out, "front"),
            _md(members[members["tier"] == tier].drop(columns="tier"), drop=()),
        ]
    return "\n".join(lines)


def _overview(run: RunData, ov: Verdict) -> str:
    """Per tier: the ranking at accuracy, and a heat map of the same."""
    if all(r.empty for r in ov.rankings.values()):
        return "## Rankings\n\n_(no closed-loop results)_\n"
    lines = ["## Rankings at accuracy\n", legend(ov) + "\n"]
    if len(ov.hosts) > 1:
        lines.append(
            f"Times of {len(ov.hosts)} hosts: the rankings use those of {md_code(ov.host or '')} "
            "only (its times, closed loops and answers); the appendix lists every host's.\n"
        )
    for tier in TIERS:
        for form in ov.classes or [None]:  # a ranking per QP class where the run has both
            table = ranking_table(ov, tier, form)
            head = f"### Tier `{tier}`" + (f", {form} form" if form else "")
            if not table.empty:
                lines += [head + "\n", _md(table, drop=())]
    lines.append(_img(figures.fig_overview(run.out, ov.rankings), run.out, "overview"))
    return "\n".join(lines)


def _summary(run: RunData) -> str:
    return "## Summary: every scenario, solver and tier\n\n" + _md(summary_table(run))


def _settings(run: RunData) -> str:
    config, env = run.config, run.env
    stream_only = [s for s in config["solvers"] if s not in run.tracked]
    lines = [
        "## Environment and settings\n",
        f"- date: {env['date']}; CPU: {env['cpu']} ({env['cores']} cores); Python "
        f"{env['python']}; {env['platform']}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in env["packages"].items() if v),
        *_machine(env),
        f"- preset: {md_code(config['preset'])}; repeats: {config['repeats']} per solver with a "
        f"compiled kernel (compiled tier), {config['backend_repeats']} in the python-api tier; "
        f"cross-validation on every {config['xval_stride']}-th QP of each stream; case time "
        f"limit {config['case_time_limit']:g} s"
        + (f"; control step τ = {config['tau']:g} s (quick)" if config.get("tau") else ""),
        f"- solvers in closed loop: {', '.join(map(md_text, run.tracked))}; on the stream "
        f"only: {', '.join(map(md_text, stream_only)) or 'none'}",
        "- shifted geometric mean of solve time in the cross-validation: shift "
        f"{config['sgm_shift'] * 1e6:g} µs, a problem not passed is charged "
        f"{config['sgm_fail_time']:g} s (qpbenchmark's convention); `sgm_ratio` is relative "
        "to the best solver of the scenario in the same tier.",
    ]
    if config.get("jobs", 1) > 1 or config.get("scheduler"):
        where = config.get("scheduler") or f"{config['jobs']} local worker processes"
        lines.append(
            f"- ran on {where}: timed cases one at a time per host (the `timing` worker), "
            "untimed work beside them"
        )
    return "\n".join(lines) + "\n"


def _machine(env: dict) -> list[str]:
    """Lines on the commit, BLAS, numba's threads and the CPU (environments of older runs
    may lack them)."""
    lines = []
    if env.get("git_commit"):
        lines.append(f"- rmpbench commit: `{env['git_commit']}`")
    if env.get("blas"):
        libs = "; ".join(
            f"{b.get('internal_api')} {b.get('version') or ''} ({b.get('num_threads')} threads)"
            for b in env["blas"]
        )
        lines.append(f"- BLAS/OpenMP libraries loaded: {libs}")
    if env.get("numba"):
        nb = env["numba"]
        lines.append(f"- numba: {nb['threads']} threads, threading layer {nb['threading_layer']}")
    cpu = env.get("cpu_details") or {}
    if cpu:
        lines.append(
            f"- CPU SIMD: {' '.join(cpu.get('simd_flags', [])) or 'unknown'}; frequency "
            f"governor: {cpu.get('governor') or 'not readable'}"
        )
    return lines


def _streams(run: RunData) -> str:
    lines = ["## Subproblem streams\n", _md(run.tables["streams"])]
    lines.append(_img(figures.fig_paths(run.out, run.scenarios, run.tracked), run.out, "paths"))
    pairs = [p for p in _DRIFT_PAIRS if p[0] in run.scenarios and p[1] in run.scenarios]
    if pairs and run.methods:
        lines += [
            "## The drift-free criterion (Fig. 2)\n",
            _img(figures.fig_drift_criterion(run.out, pairs, run.methods[0]), run.out, "drift"),
        ]
    return "\n".join(lines)


def _paper(run: RunData) -> str:
    lines = ["## Paper vs rmpbench\n", _PAPER_NOTE]
    for sc, table in paper_comparison(run.df, run.paper_point).items():
        if sc in run.scenarios:
            bound = PAPER_ERROR_BOUND[sc]
            lines += [f"### {md_code(sc)} (paper's error bound: {bound:g} m)\n", _md(table)]
    return "\n".join(lines)


def _analysis(run: RunData) -> str:
    folder = run.out / "analysis"
    if not (folder / "meta.json").is_file():
        return ""
    from rmpbench.report.analysis import analysis_section

    return analysis_section(folder, heading="##", image_prefix="analysis/")


def _appendix(run: RunData) -> str:
    """The long tables, per scenario (also in results/*.csv and the Parquet files)."""
    lines = ["## Appendix: per scenario\n"]
    for sc in run.scenarios:
        sel = {
            k: main_set_rows(v)[main_set_rows(v).scenario == sc].drop(columns=["scenario", "point"])
            if "scenario" in v
            else v
            for k, v in run.tables.items()
            if k in ("timing", "tracking", "drift", "xval")
        }
        lines += [
            f"### Scenario {md_code(sc)}\n",
            "#### Compute time per trajectory (Tables II, V)\n",
            _md(sel["timing"]),
            "#### Tracking: drift, error, iterations, per-step latency\n",
            _md(sel["tracking"]),
            "#### Joint drift θ(T) − θ(0) [rad] (Tables III, IV)\n",
            _md(sel["drift"]),
            "#### Cross-validation against the verified optimum\n",
            _md(sel["xval"]),
        ]
        lines += _scenario_figures(run, sc)
        bad = sel["tracking"]
        bad = bad[bad.status != "ok"] if not bad.empty else bad
        if not bad.empty:
            lines += ["Closed-loop cases not clean:\n"]
            lines += [
                f"- {md_code(r.solver)} ({r.tier}): {r.status}: {md_text(str(r.message))}"
                for r in bad.itertuples()
            ]
            lines.append("")
    return "\n".join(lines)


def _scenario_figures(run: RunData, sc: str) -> list[str]:
    out, methods = run.out, run.methods
    others = [s for s in run.tracked if s not in methods]
    return [
        _img(figures.fig_joints(out, sc, methods[0]), out, "joints") if methods else "",
        _img(figures.fig_errors(out, sc, methods + others), out, "errors"),
        _img(figures.fig_solve_time(out, sc, main_set_rows(run["latency"])), out, "time"),
    ]


def _errors(run: RunData) -> str:
    df = run.df
    errors = df[df.status == CaseStatus.ERROR] if "status" in df else df.iloc[0:0]
    if errors.empty:
        return ""
    return "## Cases that raised\n\n" + "\n".join(
        f"- {md_code(r.key)}: {md_text(str(r.message))}" for r in errors.itertuples()
    )


_TIERS = " ".join(f"`{t}`: {TIER_LEGEND[t]}." for t in TIERS)
_LEGEND = f"""\
- **tier**: how a time was measured, and the only times it may be compared with. {_TIERS}
  A ranking never mixes tiers.
- **time [s]**: time of one whole closed-loop trajectory in its tier (median over the
  repeats), as in the paper's Tables II and V; **us_per_step**: the same per control step.
- **drift_norm**: ‖θ(T) − θ(0)‖₂ [rad] (Tables III, IV). **max_position_error**: max over t of
  ‖r_d(t) − f(θ(t))‖₂ [m] (Figs. 4, 6). **iterations_mean/max**: per control step, warm-started
  from the previous step. **us_p50/us_p99/us_max**: per-step solve latency [µs] in the tier.
- **status** `ok`: every step solved; `failed`: some step was not solved (failed_steps counts
  them; a step the solver did not solve holds still, θ̇ = 0, while inaccurate_steps of them
  were applied: the solver said solved, the check found the answer inaccurate);
  `time_limit`: stopped at the case time limit.
- **Cross-validation**: each solver on the identical QPs along the reference trajectory (the
  loop driven by the verified optimum), warm-started from its previous answer. success_rate:
  share with status solved and ‖x − x*‖∞ ≤ the preset's success_tol; x_error: ‖x − x*‖∞
  [rad/s] of every answer with an x, whatever its status (answers_missing: QPs answered with
  no x, failures of their own); violation: worst ‖Jx − ṙ‖∞ or bound violation;
  time_us_median: per-QP solve time in the row's tier (compiled: the kernel alone;
  python-api: the whole call); internal_us_median: the solver's own clock; sgm_ratio:
  shifted geometric mean of the time relative to the best solver of the same scenario and
  tier.
"""

_PAPER_NOTE = """\
The paper's numbers are typed in from its Tables II-V (MATLAB, 5 runs); rmpbench's come from
this run. Compute times are not comparable in absolute terms (different machine, language and
implementation); the rankings are. The paper does not state its integration scheme or its
warm-start rule; rmpbench integrates θ_{k+1} = θ_k + τθ̇_k and warm-starts each step from the
previous one.
"""
