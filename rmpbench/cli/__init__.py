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

Exit status: 0 done, 1 a failure the command reports (a regression under
``--fail-on-regression``, an export whose reference failed), 2 bad usage, a configuration
file out of range, or a store that refuses (other settings, a read-only folder), 130
interrupted (the finished cases are kept).
"""

from __future__ import annotations

import argparse
import sys

from rmpbench.cli import commands, running
from rmpbench.cli.names import EXIT_USAGE, UsageError
from rmpbench.cli.parser import build_parser

_COMMANDS = {
    "list": commands.cmd_list,
    "report": commands.cmd_report,
    "merge": commands.cmd_merge,
    "compare": commands.cmd_compare,
    "bench": commands.cmd_bench,
    "analyze": commands.cmd_analyze,
    "export": commands.cmd_export,
}
_RUNS = {"run": running.cmd_run, "sweep": running.cmd_sweep}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rmpbench`` console script; returns the exit status."""
    import warnings

    from rmpbench.store import StoreWarning

    args = build_parser().parse_args(argv)
    default_show = warnings.showwarning
    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, StoreWarning):
            if str(message) not in shown:  # the store is read more than once per command
                shown.add(str(message))
                print(f"rmpbench: warning: {message}", file=sys.stderr)
            return None
        return default_show(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        return _dispatch(args, argv)
    finally:
        warnings.showwarning = default_show


def _dispatch(args: argparse.Namespace, argv: list[str] | None) -> int:
    """Run the command; every error rmpbench raises on purpose (a RmpbenchError: a bad name,
    a configuration file out of range, a store that refuses, an engine that cannot start)
    is one line on stderr and exit status 2."""
    from rmpbench.errors import RmpbenchError

    try:
        if args.command in _RUNS:
            return _RUNS[args.command](args, argv)
        return _COMMANDS[args.command](args)
    except RmpbenchError as exc:
        print(f"rmpbench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


__all__ = ["EXIT_USAGE", "UsageError", "main"]
