"""The commands that do not run cases: list, report, merge, compare, bench, analyze, export."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rmpbench.cli.names import (
    C_LIBRARY,
    UsageError,
    register_c_library,
    resolve_scenarios,
    resolve_solvers,
)


def cmd_list(args: argparse.Namespace) -> int:
    """``rmpbench list scenarios|solvers|presets|abi``."""
    if args.what == "abi":
        from rmpbench import c_abi_header

        print(c_abi_header().read_text(), end="")
    elif args.what == "scenarios":
        from rmpbench.scenario import available_scenarios, load_scenario

        for name in available_scenarios():
            print(f"{name:34s} {load_scenario(name).description}")
    elif args.what == "solvers":
        from rmpbench.registry import PLUGINS, UNAVAILABLE, available_solvers, get_solver

        items = [x.strip() for x in (args.solvers or "").split(",") if x.strip()]
        for i, item in enumerate(items):
            if not item.startswith(C_LIBRARY):
                raise UsageError(f"--solvers: {item!r}: list takes c:PATH[:PREFIX] libraries")
            register_c_library(item, items[i + 1 :])  # a refused one is listed with its reason
        for name in available_solvers():
            entry = get_solver(name)
            origin = f"  (plug-in from {PLUGINS[name]})" if name in PLUGINS else ""
            kernel = "compiled kernel" if getattr(entry, "has_kernel", False) else ""
            print(f"{name:18s} {entry.family:12s} {kernel:16s}{origin}".rstrip())
        for name, reason in UNAVAILABLE.items():
            print(f"{name:18s} not available: {reason}")
    else:
        from rmpbench.presets import available_presets, load_preset

        for name in available_presets():
            print(f"{name:8s} {load_preset(name).description}")
    return 0


def _is_sweep(folder: Path, records: list[dict]) -> bool:
    """Whether ``folder`` is a sweep's (its records are of kind "sweep", or its stored
    settings hold a grid) rather than a run's."""
    if any(r.get("kind") == "sweep" for r in records):  # records of earlier versions
        return True
    from rmpbench.store import Store, StoreError

    try:
        stored = Store(folder).stored_settings() or {}
    except StoreError:
        return False
    settings = stored.get("settings")
    return isinstance(settings, dict) and (settings.get("kind") == "sweep" or "grid" in settings)


def _rebuild(folder: Path, records: list[dict]) -> str:
    """Rebuild what a run or sweep folder's results are made of; the line saying where."""
    if _is_sweep(folder, records):
        from rmpbench.report.sweep import write_sweep_results

        table = write_sweep_results(folder)
        return f"sweep table ({len(table)} rows): {folder / 'results' / 'sweep.parquet'}"
    from rmpbench.report import write_report

    return f"report: {write_report(folder).path}"


def cmd_report(args: argparse.Namespace) -> int:
    """``rmpbench report DIR``: rebuild a run folder's report and tables, or a sweep folder's
    results/sweep.{parquet,csv} and figures."""
    from rmpbench.store import Store

    folder = Path(args.dir)
    if not Path(folder, "cases").is_dir():
        raise UsageError(f"dir: {folder} holds no run (no cases/ folder)")
    records = Store(folder).records()
    if not records:
        raise UsageError(f"dir: {folder} holds no finished case (cases/ has no readable record)")
    print(_rebuild(folder, records).removeprefix("report: "))
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    """``rmpbench merge OUT DIR...``: run (or sweep) folders of one fingerprint into one, and
    its report (a sweep's: its table)."""
    from rmpbench.merge import merge_runs
    from rmpbench.store import Store

    counts = merge_runs(args.out, args.dirs)
    print(
        f"merged {len(args.dirs)} run(s) into {args.out}: {counts['copied']} cases, "
        f"{counts['other_host']} more from other hosts, {counts['duplicates']} duplicates "
        f"skipped, {counts['replaced_errors']} errors replaced"
    )
    print(_rebuild(Path(args.out), Store(args.out).records()))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """``rmpbench compare A B``: the table, printed and written; 1 on a regression when
    ``--fail-on-regression``."""
    from rmpbench.compare import compare_runs, load_run, parse_thresholds, render

    for which, folder in (("a", args.a), ("b", args.b)):
        if _is_sweep(Path(folder), []):
            raise UsageError(
                f"{which}: {folder} is a sweep folder (`rmpbench sweep`); compare takes run "
                "folders (`rmpbench run`), whose timing, tracking and cross-validation tables "
                "a sweep does not make. A sweep's results are its results/sweep.parquet, one "
                "row per closed loop with every grid parameter a column: compare two sweeps "
                "by reading those tables"
            )
    thresholds = parse_thresholds(args.threshold)
    a, b = load_run(args.a), load_run(args.b)
    table = compare_runs(a, b, thresholds)
    md = render(table, a, b, thresholds)
    target = Path(args.out) if args.out else Path(args.b) / "compare.md"
    try:
        target.write_text(md)
    except OSError as exc:
        print(md)
        print(f"rmpbench: warning: {target} was not written: {exc}", file=sys.stderr)
    else:
        print(md)
        print(target)
    regressions = int(table["regression"].sum()) if not table.empty else 0
    return 1 if args.fail_on_regression and regressions else 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``rmpbench bench``: bench.md, printed, and its path."""
    import json

    from rmpbench.bench import run_bench
    from rmpbench.report.bench import write_bench

    if args.solvers:
        resolve_solvers(args.solvers)  # registers c:PATH libraries, refuses unknown names
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # each phase's figures are saved as it ends: an interrupted bench resumes from them
    partial = out / "bench.partial.json"
    try:
        kept = json.loads(partial.read_text()) if partial.is_file() else None
    except json.JSONDecodeError:
        kept = None  # not one this command wrote whole (it writes it atomically)

    def save(result: dict) -> None:
        temporary = partial.with_suffix(".tmp")
        temporary.write_text(json.dumps(result, indent=2, default=float))
        temporary.replace(partial)

    def progress(message: str) -> None:
        print(f"bench: {message}", file=sys.stderr)

    result = run_bench(quick=args.quick, progress=progress, kept=kept, save=save)
    (out / "bench.json").write_text(json.dumps(result, indent=2, default=float))
    partial.unlink(missing_ok=True)
    path = write_bench(result, out)
    print(path.read_text())
    print(path)
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    """``rmpbench analyze``: the analysis into --out (and its section into a run's report)."""
    from rmpbench.analysis import run_analysis
    from rmpbench.report.analysis import write_analysis

    names = resolve_scenarios(args.scenarios)
    result = run_analysis(
        names, quick=args.quick, progress=lambda msg: print(f"analyze: {msg}", file=sys.stderr)
    )
    md = write_analysis(result, args.out)
    if Path(args.out, "cases").is_dir():
        from rmpbench.report import write_report

        print(write_report(args.out).path)
    print(md)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``rmpbench export``: validate the arguments, write the test set, print where it is."""
    scenarios = resolve_scenarios(args.scenarios)
    if args.stride < 1:
        raise UsageError(f"--stride: must be ≥ 1, got {args.stride}")
    from rmpbench.export import export_streams
    from rmpbench.reference import ReferenceFailure

    try:
        path = export_streams(scenarios, Path(args.out), stride=args.stride, quick=args.quick)
    except ValueError as exc:  # a TOML decode error, a check of numpy or yourdfpy
        raise UsageError(str(exc)) from None
    except ReferenceFailure as exc:
        print(f"rmpbench: export failed: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0
