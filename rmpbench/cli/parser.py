"""The argument parser: one function per command, each adding that command's options."""

from __future__ import annotations

import argparse

from rmpbench.errors import ConfigError

_SCENARIO_NAMES = "'all', NAME[,NAME...] from `rmpbench list scenarios`, or FILE.toml"


def _quick_step() -> str:
    """The quick control step as the help states it, from solvers/run/quick.toml."""
    from rmpbench.quick import quick

    try:
        return f"τ = {quick().tau * 1e3:g} ms"
    except ConfigError as exc:  # the command that uses it says so, in one line
        return f"the control step of solvers/run/quick.toml, unreadable here: {exc}"


def _profile_run(name: str) -> dict:
    """The [run] table of solvers/run/NAME.toml as written (checked when a run reads it)."""
    from rmpbench.data import data_dir, read_toml

    try:
        return read_toml(data_dir("solvers") / "run" / f"{name}.toml").get("run", {})
    except (OSError, ConfigError):
        return {}


def _preset_words() -> str:
    """The run profile's preset and its success_tol, for run --preset's help."""
    from rmpbench.data import data_dir, read_toml

    name = _profile_run("default").get("preset", "?")
    try:
        tol = read_toml(data_dir("solvers") / f"{name}.toml")["preset"]["success_tol"]
    except (OSError, ConfigError, KeyError, TypeError):
        return f"default: the run profile's, {name}"
    return f"default: the run profile's, {name}: ‖x − x*‖∞ ≤ {tol:g}"


def _repeats_words() -> str:
    """The run profile's repeats per tier, for --repeats' help."""
    run, quick = _profile_run("default"), _profile_run("quick")
    return (
        f"default: the run profile's, {run.get('repeats', '?')} in the compiled tier and "
        f"{run.get('backend_repeats', '?')} in the python-api tier; with --quick "
        f"{quick.get('repeats', '?')} and {quick.get('backend_repeats', '?')}"
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``rmpbench`` parser with every command."""
    p = argparse.ArgumentParser(
        prog="rmpbench",
        description="Benchmark of QP solvers for repetitive motion planning (RMP) of redundant "
        "manipulators: the six PLPE methods of Zhang et al. and off-the-shelf solvers.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    for name, (add_options, summary, description) in _COMMANDS.items():
        add_options(sub.add_parser(name, help=summary, description=description))
    return p


def _engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="worker processes of a local dask cluster (default: 2 where the machine has two "
        "cores or more, else 1): the first runs the timed cases one at a time, the others the "
        "untimed work (streams, JIT warm-up)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:8786",
        help="run on an existing dask cluster instead (timed cases need workers started with "
        "`--nthreads 1 --resources timing=1`, one per host; see README)",
    )
    p.add_argument(
        "--worker-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="with --scheduler: seconds the cluster may lack the workers the cases need "
        "(a timing worker for timed cases) before the run stops (default: 60)",
    )


def _run(run: argparse.ArgumentParser) -> None:
    run.add_argument("--scenarios", default="all", help=f"{_SCENARIO_NAMES} (default: all)")
    run.add_argument(
        "--solvers",
        default="all",
        help="'all', 'plpe' (the six methods), 'qp' (off-the-shelf), or "
        "NAME[,NAME...] (default: all)",
    )
    run.add_argument(
        "--preset",
        default=None,
        help="accuracy preset from `rmpbench list presets`: the verdict's accuracy "
        f"({_preset_words()})",
    )
    run.add_argument(
        "--repeats",
        type=int,
        default=None,
        help=f"closed-loop repeats of every solver for the timing tables ({_repeats_words()})",
    )
    _engine_options(run)
    run.add_argument(
        "--out", default=None, help="output folder (default: reports/run-<date>-<time>)"
    )
    run.add_argument(
        "--quick",
        action="store_true",
        help=f"coarse control step ({_quick_step()}) and the repeats and limits of "
        "solvers/run/quick.toml: a first look",
    )
    run.add_argument(
        "--resume", action="store_true", help="skip the cases already finished in --out"
    )
    run.add_argument(
        "--no-paper",
        action="store_true",
        help="leave out the paper's comparison (the six methods at preset paper)",
    )
    run.add_argument(
        "--no-front",
        action="store_true",
        help="leave out the time–accuracy front (every solver at several accuracies)",
    )


def _sweep(sw: argparse.ArgumentParser) -> None:
    sw.add_argument("--file", default=None, help="a sweep TOML file ([sweep] and [grid])")
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="one axis of the grid (repeatable; adds to or replaces the file's)",
    )
    sw.add_argument(
        "--scenarios", default=None, help="NAME[,NAME...] or FILE.toml (default: four_petals)"
    )
    sw.add_argument("--solvers", default=None, help="NAME[,NAME...] (default: E47)")
    sw.add_argument("--preset", default=None, help="accuracy preset (default: paper)")
    sw.add_argument("--repeats", type=int, default=None, help="closed loops per grid point")
    sw.add_argument(
        "--untimed",
        action="store_true",
        help="do not time: cases run on every worker and no time is reported",
    )
    sw.add_argument(
        "--accuracy",
        action="store_true",
        help="also solve each point's subproblem stream and score it against the verified "
        "optimum (success rate, worst and p99 ‖x − x*‖∞ in the table)",
    )
    sw.add_argument(
        "--front",
        action="store_true",
        help="the time–accuracy front of the run profile (solvers/run/default.toml [front]) "
        "alone, on --scenarios (default four_petals) and --solvers (default all)",
    )
    sw.add_argument("--out", default=None, help="output folder (default: reports/sweep-<date>)")
    sw.add_argument("--resume", action="store_true", help="skip the cases already finished")
    _engine_options(sw)


def _list(lst: argparse.ArgumentParser) -> None:
    lst.add_argument("what", choices=["scenarios", "solvers", "presets", "abi"])
    lst.add_argument(
        "--solvers",
        default=None,
        help="with 'solvers': also try these C-ABI libraries, c:PATH[:PREFIX][,...]",
    )


def _report(rep: argparse.ArgumentParser) -> None:
    rep.add_argument("dir", help="a folder written by `rmpbench run`")


def _merge(mg: argparse.ArgumentParser) -> None:
    mg.add_argument("out", help="the merged folder (new, or of the same settings)")
    mg.add_argument("dirs", nargs="+", help="run folders to merge")


def _compare(cp: argparse.ArgumentParser) -> None:
    cp.add_argument("a", help="the baseline run folder")
    cp.add_argument("b", help="the run folder to check")
    cp.add_argument(
        "--threshold",
        action="append",
        default=None,
        metavar="[METRIC=]VALUE",
        help="flag changes past VALUE: relative for time, drift, error (default 0.1), "
        "absolute for success (default 0.01); METRIC= sets one (repeatable)",
    )
    cp.add_argument(
        "--fail-on-regression",
        action="store_true",
        help="exit 1 when a regression is past its threshold (for CI)",
    )
    cp.add_argument("--out", default=None, help="Markdown file to write (default: B/compare.md)")


def _bench(bench: argparse.ArgumentParser) -> None:
    bench.add_argument(
        "--quick",
        action="store_true",
        help=f"the quick control step ({_quick_step()}), fewer repeats and sizes "
        "(solvers/run/bench.toml [quick]; some minutes)",
    )
    bench.add_argument(
        "--solvers",
        default=None,
        help="more compiled-tier solvers to measure beside the registered ones: NAME or "
        "c:PATH[:PREFIX] (a C-ABI library), comma-separated",
    )
    bench.add_argument(
        "--out",
        default="reports/bench",
        help="output folder; each phase's figures are saved there as it ends "
        "(bench.partial.json), and a bench interrupted there resumes after its last phase "
        "when run again with the same sources, machine, settings and solvers",
    )


def _analyze(ana: argparse.ArgumentParser) -> None:
    ana.add_argument(
        "--scenarios",
        default="four_petals,five_star,five_star_joint5_limit,four_petals_joint5_limit",
        help="scenarios for convergence, Theorem 3 and the stress study",
    )
    ana.add_argument(
        "--quick",
        action="store_true",
        help=f"the quick control step ({_quick_step()}) and the shorter caps of "
        "solvers/run/analysis.toml [quick]",
    )
    ana.add_argument("--out", default="reports/analysis", help="output folder")


def _export(exp: argparse.ArgumentParser) -> None:
    exp.add_argument("--scenarios", required=True, help=_SCENARIO_NAMES)
    exp.add_argument(
        "--stride", type=int, default=1, help="keep every K-th control step (default: 1)"
    )
    exp.add_argument(
        "--quick",
        action="store_true",
        help=f"the coarse control step of `run --quick` ({_quick_step()})",
    )
    exp.add_argument(
        "--out",
        required=True,
        help="output folder: a new one or a previous export's (its problem files are "
        "replaced); a run's or sweep's folder is refused, as qpbenchmark's results/ would mix "
        "with the run's",
    )


#: The commands, in the order of ``rmpbench --help``: name → (the function adding its
#: options, the one-line help, the description of ``rmpbench NAME --help``, or None).
_COMMANDS = {
    "run": (
        _run,
        "run the benchmark and write the report",
        "Track every scenario in closed loop with every solver, "
        "cross-validate every solver on the subproblem stream against the "
        "verified optimum, and write CSV and Parquet tables, figures, report.md and "
        "report.html.",
    ),
    "sweep": (
        _sweep,
        "closed loops over a grid of scenario, solver and robot parameters",
        "Track scenarios with solvers at every point of a grid (lam, tau, T, kappa, "
        "nu; tol, max_iter, preset; robot.NAME such as robot.n of the planar arm); writes "
        "results/sweep.parquet (one row per case, every parameter a column), results/sweep.csv "
        "and one figure per swept parameter. Resumable like a run.",
    ),
    "list": (_list, "list scenarios, solvers or presets, or print the C ABI's header", None),
    "report": (_report, "rebuild report.md, report.html and the tables of a run folder", None),
    "merge": (
        _merge,
        "combine run folders made on several machines into one folder and report",
        "Copy the case records of run folders of one settings fingerprint into "
        "OUT (records of one case from different hosts are all kept) and write its report.",
    ),
    "compare": (
        _compare,
        "B against A: time ratios, drift, error and success rate per scenario and solver",
        "Compare run B with run A per (scenario, solver, tier): time ratio (same "
        "tier and CPU model only), drift, max error, success rate and status; flag changes "
        "past the thresholds; print and write a Markdown table.",
    ),
    "bench": (
        _bench,
        "like-for-like performance: ns/QP, closed-loop µs/step, latency, per tier",
        "Performance benchmark at preset high, like for like: every compiled-tier "
        "solver (the six methods and the compiled adapters) cold and warm on the streams and in "
        "closed loop, python-api peers, the fixed cost of a step, batch rate, scaling and JIT "
        "start-up; writes bench.md, bench.json and its figures.",
    ),
    "analyze": (
        _analyze,
        "check the paper's claims with data (convergence, Theorem 3, λ, tol/τ/κ, stress)",
        "Convergence, Theorem 3 and its smallest counterexample, M3's readings, "
        "drift against λ, accuracy against tol/τ/κ and the constraint-active scenarios; writes "
        "OUT/analysis/. Pointed at a run folder, that run's report gains the analysis section.",
    ),
    "export": (
        _export,
        "write the verified subproblem streams as a qpbenchmark test set",
        "Write every QP along the scenarios' reference trajectories (one .npz "
        "per QP), a qpbenchmark TestSet over them (rmp_streams.py), their verified optima "
        "(optima.parquet) and a README into --out.",
    ),
}
