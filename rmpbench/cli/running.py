"""``rmpbench run`` and ``rmpbench sweep``: check the options, execute the cases on the engine
with a progress bar, stop cleanly on Ctrl-C or SIGTERM (saying how to resume), print what ran.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

from rmpbench.cli.names import UsageError, resolve_preset, resolve_scenarios, resolve_solvers

#: exit status of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT).
EXIT_INTERRUPTED = 130


def resume_hint(argv: list[str] | None, out: str, command: str) -> str:
    """The command line that continues an interrupted ``command`` into ``out``."""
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


def _with_progress(
    execute: Callable[..., object],
    cases: list,
    out: str,
    resume: bool,
    hint: str,
    describe: bool,
) -> bool:
    """Run ``execute(progress=..., announce=...)`` under a tqdm bar of ``cases``; False when
    it was interrupted (the finished cases are stored; ``hint`` says how to go on)."""
    from tqdm import tqdm

    from rmpbench.runner import finished_keys

    done = finished_keys(Path(out)) if resume and Path(out, "cases").is_dir() else set()
    bars = []

    def announce(line: str) -> None:
        print(f"running on {line}", file=sys.stderr)
        bar = tqdm(total=len(cases), unit="case", dynamic_ncols=True)
        bar.update(sum(c.key in done for c in cases))
        bars.append(bar)

    def progress(case, row):
        if describe:
            bars[0].set_description(f"{case.scenario} · {case.solver or 'stream'}")
        if row.get("status") == "error":
            tqdm.write(f"{case.key}: error: {row.get('message')}")
        bars[0].update(1)

    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        execute(progress=progress, announce=announce)
    except KeyboardInterrupt:
        for bar in bars:
            bar.close()
        print(
            f"\ninterrupted: the finished cases are stored in {out}; continue with\n  {hint}",
            file=sys.stderr,
        )
        return False
    finally:
        signal.signal(signal.SIGTERM, previous)
        for bar in bars:
            bar.close()
    return True


def print_workers(out: Path) -> None:
    """Per worker process: cases, busy and JIT seconds (results/workers)."""
    from rmpbench.results import read_table

    workers = read_table(out, "workers")
    if not workers.empty:
        cols = [
            c for c in ("host", "worker", "cases", "timed_cases", "busy_s", "jit_s") if c in workers
        ]
        print("\nworkers (JIT: seconds numba spent compiling):")
        print(workers[cols].to_markdown(index=False, floatfmt=".1f"))


def default_jobs() -> int:
    """Local workers when ``--jobs`` is not given: one for the timed cases and, where the
    machine has a second core, one for the untimed work beside them."""
    return 2 if (os.cpu_count() or 1) >= 2 else 1


def _check_engine(args: argparse.Namespace) -> None:
    if args.jobs is None:
        args.jobs = default_jobs()
    if args.jobs < 1:
        raise UsageError("--jobs: must be ≥ 1")
    if args.repeats is not None and args.repeats < 1:
        raise UsageError("--repeats: must be ≥ 1")
    if args.worker_timeout is not None and not args.worker_timeout > 0:
        raise UsageError("--worker-timeout: must be > 0 seconds")
    if args.scheduler:  # before anything is made under --out
        from rmpbench.engine import check_address

        try:
            args.scheduler = check_address(args.scheduler)
        except ValueError as exc:
            raise UsageError(f"--scheduler: {exc}") from None


def cmd_run(args: argparse.Namespace, argv: list[str] | None) -> int:
    """``rmpbench run``: the case matrix into ``--out``, then the report."""
    from rmpbench.registry import get_solver
    from rmpbench.report import write_report
    from rmpbench.report.markdown import summary_table
    from rmpbench.runner import RunConfig, execute, load_run_settings

    scenarios = resolve_scenarios(args.scenarios)
    solvers = resolve_solvers(args.solvers)
    preset = resolve_preset(args.preset)
    _check_engine(args)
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
            worker_timeout=args.worker_timeout,
            quick=args.quick,
            track_solvers=[s for s in solvers if get_solver(s).family in families],
            **settings,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cases = config.cases()
    start = time.perf_counter()
    finished = _with_progress(
        lambda **kw: execute(config, resume=args.resume, **kw),
        cases,
        out,
        args.resume,
        resume_hint(argv, out, "run"),
        describe=True,
    )
    if not finished:
        return EXIT_INTERRUPTED
    report = write_report(out)
    print(summary_table(Path(out)).to_markdown(index=False, floatfmt=".3g"))
    print_workers(Path(out))
    print(f"\n{len(cases)} cases in {time.perf_counter() - start:.1f} s")
    print(f"report: {report}")
    print(out)
    return 0


def _sweep_spec(args: argparse.Namespace, out: str):
    """The SweepSpec of the command line: the file's settings, the options over them."""
    from rmpbench.sweep import SweepSpec, load_sweep_file, parse_grid

    try:
        spec_kw = load_sweep_file(args.file) if args.file else {}
        grid = dict(spec_kw.pop("grid", {}))
        grid.update(parse_grid(args.grid))
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    scenarios = args.scenarios or ",".join(spec_kw.get("scenarios", ["four_petals"]))
    spec_kw["scenarios"] = resolve_scenarios(scenarios)
    spec_kw["solvers"] = resolve_solvers(args.solvers or ",".join(spec_kw.get("solvers", ["E47"])))
    spec_kw["preset"] = resolve_preset(args.preset or spec_kw.get("preset", "paper"))
    for p in grid.get("preset", []):
        resolve_preset(p)
    if args.repeats is not None:
        spec_kw["repeats"] = args.repeats
    if args.untimed:
        spec_kw["timed"] = False
    try:
        return SweepSpec(
            grid=grid,
            out=out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            worker_timeout=args.worker_timeout,
            **spec_kw,
        )
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def cmd_sweep(args: argparse.Namespace, argv: list[str] | None) -> int:
    """``rmpbench sweep``: the grid's cases into ``--out``, then the tidy table."""
    from rmpbench.sweep import execute_sweep, write_sweep_results

    _check_engine(args)
    out = args.out or f"reports/sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    spec = _sweep_spec(args, out)
    cases = spec.cases()
    start = time.perf_counter()
    finished = _with_progress(
        lambda **kw: execute_sweep(spec, resume=args.resume, **kw),
        cases,
        out,
        args.resume,
        resume_hint(argv, out, "sweep"),
        describe=False,
    )
    if not finished:
        return EXIT_INTERRUPTED
    table = write_sweep_results(out)
    print_workers(Path(out))
    print(f"{len(cases)} cases ({len(table)} stored) in {time.perf_counter() - start:.1f} s")
    print(Path(out) / "results" / "sweep.parquet")
    return 0
