"""The pinned DAQP build as data: versions, symbols, struct layouts, defaults, masks and
exit flags of daqp 0.11.0 (its ``types.h``, ``api.h`` and ``constants.h`` on x86-64 / LP64,
where a C int is 32 bits and a pointer 64). The struct layouts are field lists; their
offsets [bytes] come from C's natural alignment (:func:`rmpbench.backends.c_library.struct`)
and their sizes are checked against the pinned ones when the library is checked."""

from __future__ import annotations

from rmpbench.backends.c_library import Struct, struct

NAME = "daqp-compiled"

#: daqp versions whose struct layouts, masks and exit flags this module is pinned to.
SUPPORTED_VERSIONS: tuple[str, ...] = ("0.11.0",)

#: The C functions the adapter calls.
SYMBOLS: tuple[str, ...] = (
    "setup_daqp_main",
    "daqp_update_ldp",
    "daqp_solve",
    "free_daqp_workspace",
    "free_daqp_ldp",
    "daqp_default_settings",
)

# -- struct layouts (daqp 0.11.0 on LP64) ---------------------------------------------------

_P = "ptr"

#: Field lists (name, kind) of the structs the adapter reads or writes, in declaration
#: order (types.h and api.h of daqp 0.11.0).
STRUCTS: dict[str, tuple[tuple[str, str], ...]] = {
    "DAQPProblem": (
        ("n", "int"),
        ("m", "int"),  # number of constraints, bounds included
        ("ms", "int"),  # number of simple bounds
        ("H", _P),
        ("f", _P),
        ("A", _P),  # (m − ms) × n, row major
        ("bupper", _P),
        ("blower", _P),
        ("sense", _P),  # int*
        ("break_points", _P),  # int*
        ("nh", "int"),
        ("problem_type", "int"),
    ),
    "DAQPSettings": (
        ("primal_tol", "double"),
        ("dual_tol", "double"),
        ("zero_tol", "double"),
        ("pivot_tol", "double"),
        ("progress_tol", "double"),
        ("cycle_tol", "int"),
        ("iter_limit", "int"),
        ("fval_bound", "double"),
        ("eps_prox", "double"),
        ("eta_prox", "double"),
        ("rho_soft", "double"),
        ("rel_subopt", "double"),
        ("abs_subopt", "double"),
        ("sing_tol", "double"),
        ("refactor_tol", "double"),
        ("time_limit", "double"),
        ("w_soft", "double"),
        ("eq_reduction", "int"),
        ("presolve", "int"),
    ),
    "DAQPResult": (
        ("x", _P),
        ("lam", _P),
        ("fval", "double"),
        ("soft_slack", "double"),
        ("exitflag", "int"),
        ("iter", "int"),
        ("nodes", "int"),
        ("solve_time", "double"),  # [s] (measured in a PROFILING build, as the wheel is)
        ("setup_time", "double"),  # [s]
    ),
    "DAQPWorkspace": (
        ("qp", _P),  # DAQPProblem*
        ("n", "int"),
        ("m", "int"),
        ("ms", "int"),
        *((name, _P) for name in ("M", "dupper", "dlower", "Rinv", "v")),
        ("sense", _P),  # int*: constraint states, the working set between solves
        ("scaling", _P),
        ("RinvD", _P),
        ("x", _P),
        *((name, _P) for name in ("xold", "lam", "lam_star", "u")),
        ("fval", "double"),
        *((name, _P) for name in ("L", "D", "xldl", "zldl")),
        ("reuse_ind", "int"),
        ("WS", _P),
        ("n_active", "int"),
        ("iterations", "int"),
        ("sing_ind", "int"),
        ("prox_mask", _P),
        ("n_prox", "int"),
        ("soft_slack", "double"),
        ("settings", _P),  # DAQPSettings*
        ("bnb", _P),
        ("outer_iter", "int"),
        *((name, _P) for name in ("hierarchy", "avi", "eq", "timer", "Mu")),
        *((name, _P) for name in ("rho_ls", "rho_us", "w_ls", "w_us")),
        ("state", "int"),
    ),
}

#: sizeof of each struct in the pinned build [bytes].
PINNED_SIZES: dict[str, int] = {
    "DAQPProblem": 80,
    "DAQPSettings": 136,
    "DAQPResult": 64,
    "DAQPWorkspace": 328,
}

LAYOUTS: dict[str, Struct] = {name: struct(name, fields) for name, fields in STRUCTS.items()}
PROBLEM = LAYOUTS["DAQPProblem"]
SETTINGS = LAYOUTS["DAQPSettings"]
RESULT = LAYOUTS["DAQPResult"]
WORKSPACE = LAYOUTS["DAQPWorkspace"]

#: What daqp_default_settings writes (constants.h), the check of the layout above.
DEFAULT_SETTINGS: dict[str, float] = {
    "primal_tol": 1e-6,
    "dual_tol": 1e-12,
    "zero_tol": 1e-11,
    "pivot_tol": 1e-8,
    "progress_tol": 1e-14,
    "cycle_tol": 10,
    "iter_limit": 10000,
    "fval_bound": 1e30,
    "eps_prox": -1e-6,
    "eta_prox": -1.0,
    "rho_soft": 1e-6,
    "rel_subopt": 0.0,
    "abs_subopt": 0.0,
    "sing_tol": 3.7e-11,
    "refactor_tol": 1e-9,
    "time_limit": 0.0,
    "w_soft": 0.0,
    "eq_reduction": 0,
    "presolve": 1,
}

# -- constants.h ---------------------------------------------------------------------------

UPDATE_RINV = 1
UPDATE_M = 2
UPDATE_V = 4
UPDATE_D = 8
UPDATE_SENSE = 16
#: The update of every solve: A (= J) changes every step, so M; f (v) and the bounds (d)
#: too; the sense is passed as in daqp.pyx's Model.update (the workspace's own in warm mode,
#: which keeps the working set; the original one in cold mode, which resets it).
UPDATE_DATA = UPDATE_M | UPDATE_V | UPDATE_D | UPDATE_SENSE

#: Constraint sense (constants.h): an equality is ACTIVE (1) | IMMUTABLE (4).
SENSE_EQUALITY = 5

EXIT_FEASIBLE = 5
EXIT_OPTIMAL_INEXACT = 4
EXIT_CONSTRAINED_POINT = 3
EXIT_SOFT_OPTIMAL = 2
EXIT_OPTIMAL = 1
EXIT_INFEASIBLE = -1
EXIT_CYCLE = -2
EXIT_UNBOUNDED = -3
EXIT_ITERLIMIT = -4
EXIT_NONCONVEX = -5
EXIT_OVERDETERMINED_INITIAL = -6
EXIT_TIMELIMIT = -7
EXIT_UNSUPPORTED = -8

#: DAQP exit flag → its name (for messages).
EXIT_NAMES: dict[int, str] = {
    EXIT_FEASIBLE: "feasible (branch and bound stopped early)",
    EXIT_OPTIMAL_INEXACT: "optimal inexact (a constraint violated by more than primal_tol)",
    EXIT_CONSTRAINED_POINT: "constrained point (hierarchical QP stopped early)",
    EXIT_SOFT_OPTIMAL: "soft optimal (a soft constraint violated)",
    EXIT_OPTIMAL: "optimal",
    EXIT_INFEASIBLE: "infeasible",
    EXIT_CYCLE: "cycling",
    EXIT_UNBOUNDED: "unbounded",
    EXIT_ITERLIMIT: "iteration limit",
    EXIT_NONCONVEX: "nonconvex (H not positive definite)",
    EXIT_OVERDETERMINED_INITIAL: "overdetermined initial working set (dependent equalities)",
    EXIT_TIMELIMIT: "time limit",
    EXIT_UNSUPPORTED: "unsupported problem",
}

#: info[INFO_EXITFLAG]: DAQP's exit flag of the last solve (or of the update that failed).
INFO_EXITFLAG = 2

#: The int64 slot of DAQPProblem's sense pointer.
PROBLEM_SENSE_SLOT = PROBLEM.offsets["sense"] // 8
