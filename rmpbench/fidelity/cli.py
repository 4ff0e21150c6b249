"""``python -m rmpbench.fidelity [--quick]``: print the Theorem 3 and the M3 sections."""

from __future__ import annotations

import argparse
import sys
import time

import rmpbench.fidelity as fidelity
from rmpbench.fidelity.m3_markdown import m3_markdown
from rmpbench.fidelity.m3_study import m3_readings
from rmpbench.fidelity.search import theorem3_counterexample
from rmpbench.fidelity.theorem3_markdown import counterexample_markdown


def main(argv: list[str] | None = None) -> int:
    """``python -m rmpbench.fidelity [--quick]``: print both sections."""
    prog = "python -m rmpbench.fidelity"
    parser = argparse.ArgumentParser(prog=prog, description=fidelity.__doc__)
    parser.add_argument("--quick", action="store_true", help="τ = 10 ms for the M3 study")
    parser.add_argument("--csv", help="also write the M3 table to this CSV file")
    args = parser.parse_args(argv)
    print(counterexample_markdown(theorem3_counterexample()))
    start = time.perf_counter()
    df = m3_readings(args.quick, progress=lambda s: print(f"  … {s}", file=sys.stderr))
    elapsed = time.perf_counter() - start
    if args.csv:
        df.to_csv(args.csv, index=False)
    print(m3_markdown(df))
    print(f"(M3 study: {elapsed:.0f} s wall{', quick' if args.quick else ''})")
    return 0
