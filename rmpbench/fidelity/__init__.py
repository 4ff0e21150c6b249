"""Fidelity to the paper: where its statements and its formulas can be read more than one way.

Part 1, Theorem 3 and M5. Theorem 3 (eq. (28)) states, for every method and every U* ∈ Ω*,

    ‖U_{k+1} − U*‖²_G ≤ ‖U_k − U*‖²_G − ρ(U_k)‖e(U_k)‖²,   G = I + (Mᵀ)⁻¹,      (28)

and M5's convergence proof (Theorem 4, eqs. (38)-(44)) rests on it. M = [[H, −Jᵀ], [J, 0]]
(eq. (19)) is not symmetric, so neither is G. :func:`theorem3_counterexample` searches the
smallest problems systematically (fewest variables n, then fewest equality rows m, then the
simplest integer data) for the first M5 iteration (eq. (26): Q = Mᵀ,
ρ = ‖e‖² / (eᵀMe + ‖Mᵀe‖²)) from U⁰ = 0 at which (28) fails, and verifies the failure in exact
rational arithmetic. The step of the proof that fails is the expansion (30):

    ‖v − ρw‖²_G = ‖v‖²_G − ρ(vᵀGw + wᵀGv) + ρ²wᵀGw,   v = U_k − U*, w = Qe(U_k),

which (30) writes with the cross term −2ρvᵀGw, i.e. as if vᵀGw = wᵀGv (G symmetric). With
GQ = I + Mᵀ, (32)-(36) bound vᵀGw = vᵀ(I+Mᵀ)e ≥ ‖e‖²; nothing bounds the other half,
wᵀGv = vᵀGᵀMᵀe = vᵀ(I + M⁻¹)Mᵀe. Since ρwᵀGw = ‖e‖² for M5, (28) holds exactly when
vᵀGw + wᵀGv ≥ 2‖e‖², and fails when wᵀGv is small enough. The search finds the smallest
counterexample at n = m = 1 (H = 1, J = 2, c = 1, rdot = 1, 0 ≤ x ≤ 1, U* = [1/2; 3/4]),
where (28) holds for k = 0 … 4 and fails at k = 5; G's symmetric part is positive definite
there (‖·‖_G is a norm), so the failure is the cross term's alone.

Part 2, M3's step length. The paper writes M3 (eq. (24)) as Q = I + M⁻¹ with
ρ = ‖e‖² / ‖(I+M⁻¹)e‖²_{I+M⁻¹}. rmpbench implements the literal reading (``rule_m3`` in
:mod:`rmpbench.plpe.methods`). Four readings are compiled here as PLPE methods for the
analysis only (registered as kernels, not in the solver registry, not in the default run):

- "M3-literal": ρ = ee / vᵀ(I+M⁻¹)v, v = (I+M⁻¹)e (rmpbench's rule, under this name),
- "M3-E47den":  ρ = ee / eᵀ(I+M⁻¹)e (E47's denominator, eq. (23)),
- "M3-Mnorm":   ρ = ee / vᵀMv, v = (I+M⁻¹)e (the M-"norm"; vᵀMv = v₁ᵀHv₁),
- "M3-2norm":   ρ = ee / vᵀv, v = (I+M⁻¹)e,

all with Q = I + M⁻¹, ee = ‖e‖². :func:`m3_readings` tracks the paper's two paths in closed
loop with each (and with E47, the paper's yardstick, and the other methods for the ranking of
Tables II and V), and :func:`m3_markdown` says which reading reproduces the paper's times.

The package: :mod:`.exact` (rational linear algebra), :mod:`.theorem3` (the exact form,
optimum and M5 trace), :mod:`.search` (the counterexample search), :mod:`.theorem3_markdown`;
:mod:`.readings` (the compiled readings, registered on import), :mod:`.m3_study` (the study
and the ranking), :mod:`.m3_markdown`. ``rmpbench analyze`` runs both and puts them in its
section.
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
