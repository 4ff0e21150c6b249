"""The words rmpbench's tables and code share, as enums: a word means one thing.

- :class:`Tier`: how a time was measured (a ranking, a "fastest" or a ratio never crosses
  tiers);
- :class:`Family`: what kind of solver a registry entry is (who wrote it and how it is
  called), never a tier: a solver of family ``c-library`` or ``plpe`` runs in the
  ``compiled`` tier *and* in the ``python-api`` tier;
- :class:`CaseStatus`: what became of one case of a run (a closed loop, a pass over a
  stream), beside :class:`rmpbench.status.Status`, what became of one solve;
- :class:`Kind`: what a case does (a closed loop, a pass over a stream, …);
- :class:`Clock`: whose clock a solver-internal time was read from;
- :data:`PLPE_METHODS`: the names of the paper's six methods.

They are ``StrEnum`` s: a member equals its value ("compiled" == Tier.COMPILED), so tables
keep plain strings and code compares with members.
"""

from __future__ import annotations

from enum import StrEnum


class Tier(StrEnum):
    """How a time was measured; :data:`TIER_LEGEND` says it in words, for every reader."""

    COMPILED = "compiled"
    SOLVER_INTERNAL = "solver-internal"
    PYTHON_API = "python-api"


#: Every tier, in the order the report shows them.
TIERS: tuple[Tier, ...] = (Tier.COMPILED, Tier.SOLVER_INTERNAL, Tier.PYTHON_API)
#: What each tier's times are: the one legend of the tiers. The report renders it, and the
#: README and docs/report.md hold :func:`tier_legend_markdown` between :data:`LEGEND_MARKERS`
#: (tests/test_docs.py keeps them equal).
TIER_LEGEND: dict[Tier, str] = {
    Tier.COMPILED: (
        "no Python per step: the whole closed loop (forward kinematics, Jacobian, QP data, "
        "solve, Euler step) is one numba function with the solver's kernel inlined and its "
        "workspace kept between steps. It holds the six PLPE methods, the structured "
        "dual-newton, the adapters that call an off-the-shelf solver's C library "
        "(daqp-compiled, osqp-compiled, quadprog-compiled: the libraries the installed wheels "
        "ship, no compiler needed), and C-ABI and numba plug-ins"
    ),
    Tier.SOLVER_INTERNAL: (
        "the solver's own clock, read in the python-api loop: what the solver says its solve "
        "took (Clarabel's `solve_time`, OSQP's, PIQP's and ProxQP's `run_time`, SCS's setup "
        "and solve times, DAQP's in `daqp-native`, the compiled adapters' libraries). A "
        "solver that reports no time of its own (DAQP, quadprog and HiGHS through qpsolvers) "
        "is timed by a wrapper around its call: its `clock` column says `wrapper`, and its "
        "time is listed but not ranked beside the solvers' own clocks"
    ),
    Tier.PYTHON_API: (
        "one `rmpbench.solve()` call per step from a Python loop (the qpsolvers, cvxpy and "
        "native adapters, Python plug-ins, and the solvers with a kernel too, so that every "
        "tier holds them): the time includes Python"
    ),
}
#: The comments that open and close the rendered legend in the README and docs/report.md.
LEGEND_MARKERS: tuple[str, str] = (
    "<!-- tier legend: rmpbench.words.tier_legend_markdown() -->",
    "<!-- end of tier legend -->",
)


def tier_legend_markdown() -> str:
    """The tiers as a Markdown list, one item per tier in report order, between the
    :data:`LEGEND_MARKERS` (what the README and docs/report.md hold verbatim)."""
    items = "\n".join(f"- `{tier}`: {TIER_LEGEND[tier]}." for tier in TIERS)
    return f"{LEGEND_MARKERS[0]}\n{items}\n{LEGEND_MARKERS[1]}"


#: The tiers a closed loop runs in (solver-internal is read from the python-api run).
LOOP_TIERS: tuple[Tier, ...] = (Tier.COMPILED, Tier.PYTHON_API)


#: The paper's six methods in its order; the index is the method code compiled code uses
#: (``rmpbench.plpe.methods.METHODS`` holds the same names, in the same order).
PLPE_METHODS: tuple[str, ...] = ("94LVI", "E47", "M3", "M4", "M5", "M6")


class Family(StrEnum):
    """What kind of solver a registry entry is.

    - PLPE: the paper's six methods (one compiled iteration core);
    - STRUCTURED: exact methods that use the RMP QP's structure (diagonal H, bounds, m
      equality rows); labelled as such, never taken for an off-the-shelf solver;
    - C_LIBRARY: an off-the-shelf solver's C library called from compiled code
      (daqp-compiled, osqp-compiled, quadprog-compiled);
    - C_ABI: a solver from outside rmpbench entering the compiled tier through the
      documented C ABI; NUMBA_PLUGIN: one entering it as a numba kernel;
    - QPSOLVERS: a qpsolvers backend; NATIVE: a solver's own Python API keeping a workspace
      between calls; CVXPY: cvxpy (a modelling cross-check); PLUGIN: a Python object from
      a plug-in package.
    """

    PLPE = "plpe"
    STRUCTURED = "structured"
    C_LIBRARY = "c-library"
    C_ABI = "c-abi"
    NUMBA_PLUGIN = "numba-plugin"
    QPSOLVERS = "qpsolvers"
    NATIVE = "native"
    CVXPY = "cvxpy"
    PLUGIN = "plugin"


class CaseStatus(StrEnum):
    """What became of one case.

    - OK: it ran, and (a closed loop) every step was solved;
    - FAILED: a closed loop with steps not solved (they hold still, θ̇ = 0);
    - TIME_LIMIT: stopped at the case time limit (its remaining steps are NOT_RUN);
    - ERROR: it raised, or its worker died (the message says which);
    - NOT_APPLICABLE: the solver does not apply to the problem (e.g. a structured method
      on a dense H); shown as "n/a", never as a failure.
    """

    OK = "ok"
    FAILED = "failed"
    TIME_LIMIT = "time_limit"
    ERROR = "error"
    NOT_APPLICABLE = "n/a"


class Kind(StrEnum):
    """What a case does.

    The concept of a solver driving the arm along the path, one QP per control step, is
    called the *closed loop* in every text (docstrings, the report, the docs). In code and
    in stored data it is ``track``: the kind ``track``, the store's ``track__…`` keys, the
    ``tracking`` table and :func:`rmpbench.tracking.track`. Those names are the store's and
    the API's, so they stay; "loop" alone means the compiled function that runs one.

    - STREAM: make a scenario's subproblem stream and its verified optima;
    - TRACK: one closed loop of a solver in a tier;
    - XVAL: one pass of a solver over a stream (the cross-validation);
    - WARMUP: compile a solver's kernels before the timed cases (untimed).
    """

    STREAM = "stream"
    TRACK = "track"
    XVAL = "xval"
    WARMUP = "warmup"


class Clock(StrEnum):
    """Whose clock a solver-internal time (``Solution.solve_time``) was read from.

    - SOLVER: the solver's own timer, as the solver reports it (Clarabel's ``solve_time``,
      OSQP's, PIQP's and ProxQP's ``info.run_time``, SCS's setup and solve times, DAQP's in
      daqp-native and the compiled adapters' C libraries);
    - WRAPPER: a timer around the solver's call (qpsolvers' or rmpbench's), where the solver
      reports no time of its own (DAQP, quadprog and HiGHS through qpsolvers): it holds the
      binding's overhead too, so it is not to be ranked beside a SOLVER clock.
    """

    SOLVER = "solver"
    WRAPPER = "wrapper"
