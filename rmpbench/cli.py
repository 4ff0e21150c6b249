"""Command line: ``rmpbench run | list | report | bench | analyze | export``.

- ``run``: the benchmark (closed loops per timing tier, cross-validation, report);
- ``list``: scenarios, solvers (with their family, kernel, plug-in origin), presets;
- ``report``: rebuild report.md, report.html and the tables of a run folder;
- ``bench``: the like-for-like performance benchmark (bench.md);
- ``analyze``: the paper's claims checked with data (adds a section to a run's report);
- ``export``: the verified subproblem streams as a qpbenchmark test set.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad name on the command line (exit status 2)."""


def _split(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


def resolve_scenarios(value: str) -> list[str]:
    """'all', a comma list of names, or .toml paths."""
    from rmpbench.scenario import available_scenarios, load_scenario

    valid = available_scenarios()
    if value == "all":
        return valid
    names = _split(value)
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
    names = _split(value)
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
    run.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="cases in parallel (default 1; parallel timings are not comparable)",
    )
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


def _cmd_run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from rmpbench.registry import get_solver
    from rmpbench.report import write_report
    from rmpbench.report.markdown import summary_table
    from rmpbench.runner import RunConfig, execute, load_run_settings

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
    config = RunConfig(
        scenarios=scenarios,
        solvers=solvers,
        preset=preset,
        out=out,
        jobs=args.jobs,
        quick=args.quick,
        track_solvers=[s for s in solvers if get_solver(s).family in families],
        **settings,
    )
    cases = config.cases()
    bar = tqdm(total=len(cases), unit="case", dynamic_ncols=True)
    if args.resume:
        from rmpbench.runner import finished_keys

        bar.update(sum(c.key in finished_keys(Path(out)) for c in cases))

    def progress(case, row):
        bar.set_description(f"{case.scenario} · {case.solver or 'stream'}")
        if row.get("status") == "error":
            tqdm.write(f"{case.key}: error: {row.get('message')}")
        bar.update(1)

    start = time.perf_counter()
    try:
        execute(config, resume=args.resume, progress=progress)
    except KeyboardInterrupt:
        bar.close()
        print(
            f"\ninterrupted: finished cases are kept; continue with "
            f"`rmpbench run ... --out {out} --resume`",
            file=sys.stderr,
        )
        return 130
    bar.close()
    report = write_report(out)
    table = summary_table(Path(out))
    print(table.to_markdown(index=False, floatfmt=".3g"))
    print(f"\n{len(cases)} cases in {time.perf_counter() - start:.1f} s")
    print(f"report: {report}")
    print(out)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rmpbench`` console script."""
    args = _parser().parse_args(argv)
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
            from rmpbench.report import write_report

            if not Path(args.dir, "cases").is_dir():
                raise UsageError(f"dir: {args.dir} holds no run (no cases/ folder)")
            print(write_report(args.dir))
            return 0
        return _cmd_run(args)
    except UsageError as exc:
        print(f"rmpbench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
