"""Fidelity to the paper: where its statements and its formulas can be read more than one way.

Part 1: :func:`theorem3_counterexample` finds the smallest problem on which M5 breaks
Theorem 3's inequality (28), and verifies it in exact rational arithmetic. Part 2:
:func:`m3_readings` tracks the paper's paths with four readings of M3's step length (eq. (24)),
and :func:`m3_markdown` says which one reproduces the paper's times. ``rmpbench analyze`` runs
both. The derivations: docs/method.md, "Where the paper reads two ways".
"""

from __future__ import annotations

from rmpbench.fidelity.m3_markdown import m3_markdown
from rmpbench.fidelity.m3_study import (
    MAX_RUNS,
    MIN_TIMED,
    OTHERS,
    PAPER_PATHS,
    PRESETS,
    RATIO_FACTOR,
    m3_conclusion,
    m3_ranking,
    m3_readings,
    paper_times,
)
from rmpbench.fidelity.readings import (
    M3_DENOMINATORS,
    M3_READINGS,
    reading_solver,
    rule_m3_2norm,
    rule_m3_e47den,
    rule_m3_mnorm,
)
from rmpbench.fidelity.search import (
    SEARCH_ITERATIONS,
    SEARCH_MAX_ENTRY,
    candidates,
    complexity,
    first_failure,
    search_class,
    theorem3_counterexample,
)
from rmpbench.fidelity.theorem3 import (
    OMEGA,
    exact_error,
    exact_form,
    exact_m5_rule,
    exact_m5_trace,
    exact_optimum,
)
from rmpbench.fidelity.theorem3_markdown import counterexample_markdown

__all__ = [
    "M3_DENOMINATORS",
    "M3_READINGS",
    "MAX_RUNS",
    "MIN_TIMED",
    "OMEGA",
    "OTHERS",
    "PAPER_PATHS",
    "PRESETS",
    "RATIO_FACTOR",
    "SEARCH_ITERATIONS",
    "SEARCH_MAX_ENTRY",
    "candidates",
    "complexity",
    "counterexample_markdown",
    "exact_error",
    "exact_form",
    "exact_m5_rule",
    "exact_m5_trace",
    "exact_optimum",
    "first_failure",
    "m3_conclusion",
    "m3_markdown",
    "m3_ranking",
    "m3_readings",
    "paper_times",
    "reading_solver",
    "rule_m3_2norm",
    "rule_m3_e47den",
    "rule_m3_mnorm",
    "search_class",
    "theorem3_counterexample",
]
