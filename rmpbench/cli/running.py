"""``rmpbench run`` and ``rmpbench sweep``: check the options, execute the cases on the engine
with a progress bar, stop cleanly on Ctrl-C or SIGTERM (saying how to resume), print what ran.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rmpbench.cli.names import UsageError, resolve_preset, resolve_scenarios, resolve_solvers
from rmpbench.errors import ConfigError
from rmpbench.words import CaseStatus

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


@contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt inside the block, as Ctrl-C does."""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _write_tables(write: Callable[[], object], out: str, hint: str) -> bool:
    """``write()`` (the tables, figures and report of the stored cases) with Ctrl-C and
    SIGTERM stopping it; False when they did, saying that every case is kept and how to
    write the tables again (the command with --resume runs nothing and writes them)."""
    try:
        with _sigterm_interrupts():
            write()
    except KeyboardInterrupt:
        print(
            f"\ninterrupted while writing the tables: every case is stored in {out}; write "
            f"them with\n  {hint}",
            file=sys.stderr,
        )
        return False
    return True


#: The progress bar: cases done of all, the time elapsed and the time left (Eta).
_BAR = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"


def _with_progress(
    execute: Callable[..., object],
    config,
    resume: bool,
    hint: str,
    describe: bool,
) -> bool:
    """Run ``execute(progress=..., announce=...)`` under a tqdm bar of ``config``'s cases,
    with the time left by :class:`rmpbench.timeline.Eta`; False when it was interrupted
    (the finished cases are stored; ``hint`` says how to go on)."""
    from tqdm import tqdm

    from rmpbench.store import Store
    from rmpbench.timeline import Eta

    cases, out = config.cases(), config.out
    done = Store(out).done_keys() if resume and Path(out, "cases").is_dir() else set()
    s = config.settings
    eta = Eta([c for c in cases if c.key not in done], config.jobs, s.loop_budget, s.xval_budget)
    bars = []

    def announce(line: str) -> None:
        print(f"running on {line}", file=sys.stderr)
        bar = tqdm(total=len(cases), unit="case", dynamic_ncols=True, bar_format=_BAR)
        bar.update(sum(c.key in done for c in cases))
        bars.append(bar)

    def progress(case, row):
        if describe:
            bars[0].set_description(f"{case.scenario} · {case.solver or 'stream'}")
        if row.get("status") == CaseStatus.ERROR:
            tqdm.write(f"{case.key}: error: {row.get('message')}")
        eta.done(case, row.get("task_seconds"))
        left = eta.seconds()  # inf: a budget without end (a sweep's), and nothing seen yet
        text = f"left ~{tqdm.format_interval(left)}" if math.isfinite(left) else ""
        bars[0].set_postfix_str(text, refresh=False)
        bars[0].update(1)

    try:
        with _sigterm_interrupts():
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
        except ConfigError as exc:
            raise UsageError(f"--scheduler: {exc}") from None


def _execute(config, args, argv, command: str) -> bool:
    """Check ``config`` (every scenario at every point), then run its cases under the
    progress bar; False when interrupted."""
    from rmpbench.run import execute

    try:
        config.check()
    except (ValueError, OSError) as exc:  # a scenario file read by rmpbench.scenario
        raise UsageError(str(exc)) from None
    return _with_progress(
        lambda **kw: execute(config, resume=args.resume, **kw),
        config,
        args.resume,
        resume_hint(argv, config.out, command),
        describe=command == "run",
    )


def engine_options(args: argparse.Namespace) -> dict[str, Any]:
    """--jobs, --scheduler and --worker-timeout as the engine's keyword arguments (one
    spelling for run, sweep and sweep --front)."""
    return {"jobs": args.jobs, "scheduler": args.scheduler, "worker_timeout": args.worker_timeout}


def cmd_run(args: argparse.Namespace, argv: list[str] | None) -> int:
    """``rmpbench run``: the case matrix into ``--out``, then the report; the console ends
    with the verdict per tier and the report's path."""
    from rmpbench.report import write_report
    from rmpbench.run_config import run_config

    scenarios = resolve_scenarios(args.scenarios)
    solvers = resolve_solvers(args.solvers)
    preset = resolve_preset(args.preset) if args.preset else None
    _check_engine(args)
    out = args.out or f"reports/run-{time.strftime('%Y%m%d-%H%M%S')}"
    config = run_config(
        scenarios,
        solvers,
        out=out,
        preset=preset,
        quick=args.quick,
        repeats=args.repeats,
        paper=not args.no_paper,
        front=not args.no_front,
        **engine_options(args),
    )
    start = time.perf_counter()
    if not _execute(config, args, argv, "run"):
        return EXIT_INTERRUPTED
    written: list[Path] = []
    if not _write_tables(
        lambda: written.append(write_report(out)), out, resume_hint(argv, out, "run")
    ):
        return EXIT_INTERRUPTED
    report = written[0]
    print_workers(Path(out))
    print(f"\n{len(config.cases())} cases in {time.perf_counter() - start:.1f} s\n")
    print_verdict(report.verdict)
    print_timeline(Path(out))
    print(f"\nreport: {report.path}")
    return 0


def print_timeline(out: Path) -> None:
    """Where the run's time went (:mod:`rmpbench.timeline`), from results/cases and the
    report's stored seconds."""
    from rmpbench.report.timeline import console
    from rmpbench.results import read_table
    from rmpbench.timeline import report_seconds, timeline

    cases = read_table(out, "cases")
    if not cases.empty and {"kind", "task_seconds"} <= set(cases.columns):
        print("\n" + console(timeline(cases, report_seconds(out))))


def print_verdict(verdict) -> None:
    """The verdict the report states (its first screen), as plain text."""
    from rmpbench.report.overview import sentences

    for line in sentences(verdict, markdown=False):
        print("- " + line)


def _sweep_spec(args: argparse.Namespace, out: str):
    """The SweepSpec of the command line: the file's settings, the options over them."""
    from rmpbench.grid import parse_grid
    from rmpbench.sweep import SweepSpec, load_sweep_file

    try:
        spec_kw = load_sweep_file(args.file) if args.file else {}
        grid = dict(spec_kw.pop("grid", {}))
        grid.update(parse_grid(args.grid))
    except OSError as exc:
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
    if args.accuracy:
        spec_kw["accuracy"] = True
    try:
        return SweepSpec(grid=grid, out=out, **engine_options(args), **spec_kw)
    except TypeError as exc:
        raise UsageError(str(exc)) from None


def _front_config(args: argparse.Namespace, out: str):
    """``rmpbench sweep --front``: the run profile's time–accuracy front alone."""
    from rmpbench.sweep import front_config

    scenarios = resolve_scenarios(args.scenarios or "four_petals")
    solvers = resolve_solvers(args.solvers or "all")
    preset = resolve_preset(args.preset) if args.preset else None
    return front_config(scenarios, solvers, out=out, preset=preset, **engine_options(args))


def cmd_sweep(args: argparse.Namespace, argv: list[str] | None) -> int:
    """``rmpbench sweep``: the grid's cases into ``--out``, then the tidy table."""
    from rmpbench.report.sweep import write_sweep_results

    _check_engine(args)
    out = args.out or f"reports/sweep-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.front:
        if args.grid or args.file:
            raise UsageError("--front: the front's grid is the run profile's; drop --grid/--file")
        config = _front_config(args, out)
    else:
        config = _sweep_spec(args, out).config()
    start = time.perf_counter()
    if not _execute(config, args, argv, "sweep"):
        return EXIT_INTERRUPTED
    tables: list = []
    hint = resume_hint(argv, out, "sweep")
    if not _write_tables(lambda: tables.append(write_sweep_results(out)), out, hint):
        return EXIT_INTERRUPTED
    table = tables[0]
    print_workers(Path(out))
    cases = config.cases()
    print(
        f"{len(cases)} cases ({len(table)} closed loops stored) in "
        f"{time.perf_counter() - start:.1f} s"
    )
    print(Path(out) / "results" / "sweep.parquet")
    errors = table["status"].eq("error").sum() if "status" in table else 0
    if len(table) and errors == len(table):
        print(f"rmpbench: error: every case of the sweep failed; see {out}/cases", file=sys.stderr)
        return 1
    return 0
