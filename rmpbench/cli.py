"""Command line: ``rmpbench run | sweep | list | report | merge | compare | bench | analyze |
export``.

- ``run``: the benchmark (closed loops per timing tier, cross-validation, report), locally
  (``--jobs``) or on a dask cluster (``--scheduler``);
- ``sweep``: closed loops over a grid of scenario, solver and robot parameters;
- ``list``: scenarios, solvers (with their family, kernel, plug-in origin), presets;
- ``report``: rebuild report.md, report.html and the tables of a run folder;
- ``merge``: combine run folders made on several machines;
- ``compare``: run B against run A, with thresholds for CI;
- ``bench``: the like-for-like performance benchmark (bench.md);
- ``analyze``: the paper's claims checked with data (adds a section to a run's report);
- ``export``: the verified subproblem streams as a qpbenchmark test set.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import time
from pathlib import Path

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad name on the command line (exit status 2)."""


def _split(value: str, what: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise UsageError(f"{what}: no {what} given ({value!r}); name at least one, or 'all'")
    return names


def resolve_scenarios(value: str) -> list[str]:
    """'all', a comma list of names, or .toml paths (absolute or relative)."""
    from rmpbench.scenario import available_scenarios, load_scenario

    valid = available_scenarios()
    if value == "all":
        return valid
    names = _split(value, "scenarios")
    for name in names:
        try:
            load_scenario(name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    return names


def resolve_solvers(value: str) -> list[str]:
    """'all', 'plpe', 'qp', or a comma list of registry names."""
    from rmpbench.registry import available_solvers

    if value in ("all", "plpe", "qp"):
        return available_solvers(None if value == "all" else value)
    names = _split(value, "solvers")
    valid = available_solvers()
    bad = [n for n in names if n not in valid]
    if bad:
        raise UsageError(
            f"solver: unknown solver(s) {', '.join(bad)}; valid solvers: "
            f"{', '.join(valid)} (or all, plpe, qp)"
        )
    return names


def resolve_preset(value: str) -> str:
    from rmpbench.presets import available_presets

    if value not in available_presets():
        raise UsageError(
            f"preset: unknown preset {value!r}; valid presets: {', '.join(available_presets())}"
        )
    return value


def _engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="worker processes of a local dask cluster (default 1): the first runs the timed "
        "cases one at a time, the others the untimed work (streams, JIT warm-up)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:8786",
        help="run on an existing dask cluster instead (timed cases need workers started with "
        "`--nthreads 1 --resources timing=1`, one per host; see README)",
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rmpbench",
        description="Benchmark of QP solvers for repetitive motion planning (RMP) of redundant "
        "manipulators: the six PLPE methods of Zhang et al. and off-the-shelf solvers.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run",
        help="run the benchmark and write the report",
        description="Track every scenario in closed loop with every solver, "
        "cross-validate every solver on the subproblem stream against the "
        "verified optimum, and write CSV tables, figures and report.md.",
    )
    run.add_argument(
        "--scenarios",
        default="all",
        help="'all', NAME[,NAME...] from `rmpbench list scenarios`, or FILE.toml (default: all)",
    )
    run.add_argument(
        "--solvers",
        default="all",
        help="'all', 'plpe' (the six methods), 'qp' (off-the-shelf), or "
        "NAME[,NAME...] (default: all)",
    )
    run.add_argument(
        "--preset",
        default="paper",
        help="accuracy preset from `rmpbench list presets` (default: paper)",
    )
    run.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="closed-loop repeats of every solver for the timing tables "
        "(default: 5 for PLPE methods, 1 for off-the-shelf solvers)",
    )
    _engine_options(run)
    run.add_argument(
        "--out", default=None, help="output folder (default: reports/run-<date>-<time>)"
    )
    run.add_argument(
        "--quick",
        action="store_true",
        help="coarse control step (τ = 20 ms) and one repeat: a first look",
    )
    run.add_argument(
        "--resume", action="store_true", help="skip the cases already finished in --out"
    )
    lst = sub.add_parser("list", help="list scenarios, solvers or presets")
    lst.add_argument("what", choices=["scenarios", "solvers", "presets"])
    bench = sub.add_parser(
        "bench",
        help="measure ns/iteration, µs/solve, closed-loop µs/step, batch rate, scaling",
        description="Performance benchmark at preset high: every PLPE method and backend in "
        "one process and one run; writes bench.md, bench.json and scaling.png.",
    )
    bench.add_argument(
        "--quick",
        action="store_true",
        help="coarse control step (τ = 5 ms), fewer repeats and sizes (some minutes)",
    )
    bench.add_argument("--out", default="reports/bench", help="output folder")
    ana = sub.add_parser(
        "analyze",
        help="check the paper's claims with data (convergence, Theorem 3, λ, tol/τ/κ, stress)",
        description="Convergence, Theorem 3, drift against λ, accuracy against tol/τ/κ and the "
        "constraint-active scenarios; writes OUT/analysis/. Pointed at a run folder, that run's "
        "report.md gains the analysis section.",
    )
    ana.add_argument(
        "--scenarios",
        default="four_petals,five_star,five_star_joint5_limit,four_petals_joint5_limit",
        help="scenarios for convergence, Theorem 3 and the stress study",
    )
    ana.add_argument("--quick", action="store_true", help="τ = 10 ms and shorter caps")
    ana.add_argument("--out", default="reports/analysis", help="output folder")
    rep = sub.add_parser("report", help="rebuild report.md and the tables of a run folder")
    rep.add_argument("dir", help="a folder written by `rmpbench run`")
    sw = sub.add_parser(
        "sweep",
        help="closed loops over a grid of scenario, solver and robot parameters",
        description="Track scenarios with solvers at every point of a grid (lam, tau, T, kappa, "
        "nu; tol, max_iter, preset; robot.NAME such as robot.n of the planar arm); writes "
        "results/sweep.parquet (one row per case, every parameter a column), results/sweep.csv "
        "and one figure per swept parameter. Resumable like a run.",
    )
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
    sw.add_argument("--out", default=None, help="output folder (default: reports/sweep-<date>)")
    sw.add_argument("--resume", action="store_true", help="skip the cases already finished")
    _engine_options(sw)
    mg = sub.add_parser(
        "merge",
        help="combine run folders made on several machines into one folder and report",
        description="Copy the case records of run folders of one settings fingerprint into "
        "OUT (records of one case from different hosts are all kept) and write its report.",
    )
    mg.add_argument("out", help="the merged folder (new, or of the same settings)")
    mg.add_argument("dirs", nargs="+", help="run folders to merge")
    cp = sub.add_parser(
        "compare",
        help="B against A: time ratios, drift, error and success rate per scenario and solver",
        description="Compare run B with run A per (scenario, solver, tier): time ratio (same "
        "tier and CPU model only), drift, max error, success rate and status; flag changes "
        "past the thresholds; print and write a Markdown table.",
    )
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
    _add_export_parser(sub)
    return p


def _add_export_parser(sub) -> None:
    """The `export` subcommand's options."""
    exp = sub.add_parser(
        "export",
        help="write the verified subproblem streams as a qpbenchmark test set",
        description="Write every QP along the scenarios' reference trajectories (one .npz "
        "per QP), a qpbenchmark TestSet over them (rmp_streams.py), their verified optima "
        "(optima.parquet) and a README into --out.",
    )
    exp.add_argument(
        "--scenarios",
        required=True,
        help="'all', NAME[,NAME...] from `rmpbench list scenarios`, or FILE.toml",
    )
    exp.add_argument(
        "--stride", type=int, default=1, help="keep every K-th control step (default: 1)"
    )
    exp.add_argument(
        "--quick", action="store_true", help="the coarse control step of `run --quick`"
    )
    exp.add_argument("--out", required=True, help="output folder")


def _cmd_export(args: argparse.Namespace) -> int:
    """`rmpbench export`: validate the arguments, write the test set, print where it is."""
    scenarios = resolve_scenarios(args.scenarios)
    if args.stride < 1:
        raise UsageError(f"--stride: must be ≥ 1, got {args.stride}")
    from rmpbench.export import export_streams
    from rmpbench.reference import ReferenceFailure

    try:
        path = export_streams(scenarios, Path(args.out), stride=args.stride, quick=args.quick)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except ReferenceFailure as exc:
        print(f"rmpbench: export failed: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


def _cmd_list(what: str) -> int:
    if what == "scenarios":
        from rmpbench.scenario import available_scenarios, load_scenario

        for name in available_scenarios():
            print(f"{name:34s} {load_scenario(name).description}")
    elif what == "solvers":
        from rmpbench.registry import PLUGINS, UNAVAILABLE, available_solvers, get_solver

        for name in available_solvers():
            entry = get_solver(name)
            origin = f"  (plug-in from {PLUGINS[name]})" if name in PLUGINS else ""
            kernel = "compiled kernel" if getattr(entry, "has_kernel", False) else ""
            print(f"{name:18s} {entry.family:10s} {kernel:16s}{origin}".rstrip())
        for name, reason in UNAVAILABLE.items():
            print(f"{name:18s} not available: {reason}")
    else:
        from rmpbench.presets import available_presets, load_preset

        for name in available_presets():
            print(f"{name:8s} {load_preset(name).description}")
    return 0


def _resume_hint(argv: list[str] | None, out: str, command: str = "run") -> str:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] != command:
        args = [command, *args]
    if "--out" not in args:
        args += ["--out", out]
    if "--resume" not in args:
        args.append("--resume")
    return "rmpbench " + " ".join(shlex.quote(a) for a in args)


def _on_sigterm(signum, frame):
    raise KeyboardInterrupt


def _cmd_run(args: argparse.Namespace, argv: list[str] | None) -> int:
    from tqdm import tqdm

    from rmpbench.registry import get_solver
    from rmpbench.report import write_report
    from rmpbench.report.markdown import summary_table
    from rmpbench.runner import RunConfig, execute, finished_keys, load_run_settings

    scenarios = resolve_scenarios(args.scenarios)
    solvers = resolve_solvers(args.solvers)
    preset = resolve_preset(args.preset)
    if args.repeats is not None and args.repeats < 1:
        raise UsageError("--repeats: must be ≥ 1")
    if args.jobs < 1:
        raise UsageError("--jobs: must be ≥ 1")
    settings = load_run_settings("quick" if args.quick else "default")
    families = settings.pop("track_families")
    if args.repeats is not None:
        settings["repeats"] = settings["backend_repeats"] = args.repeats
    out = args.out or f"reports/run-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        config = RunConfig(
            scenarios=scenarios,
            solvers=solvers,
            preset=preset,
            out=out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            quick=args.quick,
            track_solvers=[s for s in solvers if get_solver(s).family in families],
            **settings,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cases = config.cases()
    done = finished_keys(Path(out)) if args.resume and Path(out, "cases").is_dir() else set()
    bars = []

    def announce(line: str) -> None:
        print(f"running on {line}", file=sys.stderr)
        bar = tqdm(total=len(cases), unit="case", dynamic_ncols=True)
        bar.update(sum(c.key in done for c in cases))
        bars.append(bar)

    def progress(case, row):
        bar = bars[0]
        bar.set_description(f"{case.scenario} · {case.solver or 'stream'}")
        if row.get("status") == "error":
            tqdm.write(f"{case.key}: error: {row.get('message')}")
        bar.update(1)

    start = time.perf_counter()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        execute(config, resume=args.resume, progress=progress, announce=announce)
    except KeyboardInterrupt:
        for bar in bars:
            bar.close()
        print(
            f"\ninterrupted: the finished cases are stored in {out}; continue with\n  "
            + _resume_hint(argv, out),
            file=sys.stderr,
        )
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        for bar in bars:
            bar.close()
    report = write_report(out)
    table = summary_table(Path(out))
    print(table.to_markdown(index=False, floatfmt=".3g"))
    _print_workers(Path(out))
    print(f"\n{len(cases)} cases in {time.perf_counter() - start:.1f} s")
    print(f"report: {report}")
    print(out)
    return 0


def _show_store_warning(message, category, filename, lineno, file=None, line=None):
    print(f"rmpbench: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rmpbench`` console script."""
    import warnings

    from rmpbench.store import StoreWarning

    args = _parser().parse_args(argv)
    default_show = warnings.showwarning

    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, StoreWarning):
            if str(message) not in shown:  # the store is read more than once per command
                shown.add(str(message))
                _show_store_warning(message, category, filename, lineno, file, line)
            return None
        return default_show(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        return _main(args, argv)
    finally:
        warnings.showwarning = default_show


def _main(args: argparse.Namespace, argv: list[str] | None) -> int:
    from rmpbench.engine import EngineError
    from rmpbench.store import StoreError

    try:
        if args.command == "list":
            return _cmd_list(args.what)
        if args.command == "bench":
            from rmpbench.bench import run_bench

            path = run_bench(
                args.out,
                quick=args.quick,
                progress=lambda msg: print(f"bench: {msg}", file=sys.stderr),
            )
            print(path.read_text())
            print(path)
            return 0
        if args.command == "analyze":
            from rmpbench.analysis import run_analysis

            names = resolve_scenarios(args.scenarios)
            md = run_analysis(
                names,
                args.out,
                quick=args.quick,
                progress=lambda msg: print(f"analyze: {msg}", file=sys.stderr),
            )
            if Path(args.out, "cases").is_dir():
                from rmpbench.report import write_report

                print(write_report(args.out))
            print(md)
            return 0
        if args.command == "export":
            return _cmd_export(args)
        if args.command == "report":
            return _cmd_report(args.dir)
        if args.command == "sweep":
            return _cmd_sweep(args, argv)
        if args.command == "merge":
            return _cmd_merge(args.out, args.dirs)
        if args.command == "compare":
            return _cmd_compare(args)
        return _cmd_run(args, argv)
    except (UsageError, StoreError, EngineError) as exc:
        print(f"rmpbench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


def _print_workers(out: Path) -> None:
    """Per worker process: cases, busy and JIT seconds (results/workers)."""
    from rmpbench.results import read_table

    workers = read_table(out, "workers")
    if not workers.empty:
        cols = [
            c for c in ("host", "worker", "cases", "timed_cases", "busy_s", "jit_s") if c in workers
        ]
        print("\nworkers (JIT: seconds numba spent compiling):")
        print(workers[cols].to_markdown(index=False, floatfmt=".1f"))


def _cmd_sweep(args: argparse.Namespace, argv: list[str] | None) -> int:
    from tqdm import tqdm

    from rmpbench.runner import finished_keys
    from rmpbench.sweep import SweepSpec, execute_sweep, load_sweep_file, parse_grid

    try:
        spec_kw = load_sweep_file(args.file) if args.file else {}
        grid = dict(spec_kw.pop("grid", {}))
        grid.update(parse_grid(args.grid))
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    if args.scenarios is not None:
        spec_kw["scenarios"] = resolve_scenarios(args.scenarios)
    else:
        spec_kw["scenarios"] = resolve_scenarios(
            ",".join(spec_kw.get("scenarios", ["four_petals"]))
        )
    if args.solvers is not None:
        spec_kw["solvers"] = resolve_solvers(args.solvers)
    else:
        spec_kw["solvers"] = resolve_solvers(",".join(spec_kw.get("solvers", ["E47"])))
    spec_kw["preset"] = resolve_preset(args.preset or spec_kw.get("preset", "paper"))
    for p in grid.get("preset", []):
        resolve_preset(p)
    if args.repeats is not None:
        spec_kw["repeats"] = args.repeats
    if args.untimed:
        spec_kw["timed"] = False
    if args.jobs < 1:
        raise UsageError("--jobs: must be ≥ 1")
    out = args.out or f"reports/sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        spec = SweepSpec(grid=grid, out=out, jobs=args.jobs, scheduler=args.scheduler, **spec_kw)
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    cases = spec.cases()
    done = finished_keys(Path(out)) if args.resume and Path(out, "cases").is_dir() else set()
    bars = []

    def announce(line: str) -> None:
        print(f"running on {line}", file=sys.stderr)
        bar = tqdm(total=len(cases), unit="case", dynamic_ncols=True)
        bar.update(sum(c.key in done for c in cases))
        bars.append(bar)

    def progress(case, row):
        if row.get("status") == "error":
            tqdm.write(f"{case.key}: error: {row.get('message')}")
        bars[0].update(1)

    from rmpbench.sweep import write_sweep_results

    start = time.perf_counter()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        execute_sweep(spec, resume=args.resume, progress=progress, announce=announce)
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: the finished cases are stored in {out}; continue with\n  "
            + _resume_hint(argv, out, "sweep"),
            file=sys.stderr,
        )
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        for bar in bars:
            bar.close()
    table = write_sweep_results(out)
    _print_workers(Path(out))
    print(f"{len(cases)} cases ({len(table)} stored) in {time.perf_counter() - start:.1f} s")
    print(Path(out) / "results" / "sweep.parquet")
    return 0


def _cmd_merge(out: str, dirs: list[str]) -> int:
    from rmpbench.merge import merge_runs
    from rmpbench.report import write_report

    counts = merge_runs(out, dirs)
    print(
        f"merged {len(dirs)} run(s) into {out}: {counts['copied']} cases, "
        f"{counts['other_host']} more from other hosts, {counts['duplicates']} duplicates "
        f"skipped, {counts['replaced_errors']} errors replaced"
    )
    print(f"report: {write_report(out)}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rmpbench.compare import compare_runs, load_run, parse_thresholds, render

    try:
        thresholds = parse_thresholds(args.threshold)
        a, b = load_run(args.a), load_run(args.b)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    table = compare_runs(a, b, thresholds)
    md = render(table, a, b, thresholds)
    target = Path(args.out) if args.out else Path(args.b) / "compare.md"
    try:
        target.write_text(md)
    except OSError as exc:
        print(f"rmpbench: warning: cannot write {target}: {exc}", file=sys.stderr)
    print(md)
    print(target)
    regressions = int(table["regression"].sum()) if not table.empty else 0
    return 1 if args.fail_on_regression and regressions else 0


def _cmd_report(folder: str) -> int:
    from rmpbench.report import write_report
    from rmpbench.runner import load_cases

    if not Path(folder, "cases").is_dir():
        raise UsageError(f"dir: {folder} holds no run (no cases/ folder)")
    if not load_cases(Path(folder)):
        raise UsageError(f"dir: {folder} holds no finished case (cases/ has no readable record)")
    print(write_report(folder))
    return 0


__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
