"""The pinned DAQP build as data: versions, symbols, struct layouts, defaults, masks and
exit flags of daqp 0.11.0 (its ``types.h``, ``api.h`` and ``constants.h`` on x86-64 / LP64,
where a C int is 32 bits and a pointer 64). Offsets are in bytes."""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import read_field, write_field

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

# -- struct layouts (byte offsets, daqp 0.11.0 on LP64) -----------------------------------

#: DAQPProblem (types.h): field → byte offset; size in PROBLEM_SIZE.
PROBLEM: dict[str, int] = {
    "n": 0,  # int
    "m": 4,  # int: number of constraints, bounds included
    "ms": 8,  # int: number of simple bounds
    "H": 16,  # double*
    "f": 24,  # double*
    "A": 32,  # double*: (m − ms) × n, row major
    "bupper": 40,  # double*
    "blower": 48,  # double*
    "sense": 56,  # int*
    "break_points": 64,  # int*
    "nh": 72,  # int
    "problem_type": 76,  # int
}
PROBLEM_SIZE = 80

#: DAQPSettings (types.h): field → (byte offset, "d" double or "i" int).
SETTINGS: dict[str, tuple[int, str]] = {
    "primal_tol": (0, "d"),
    "dual_tol": (8, "d"),
    "zero_tol": (16, "d"),
    "pivot_tol": (24, "d"),
    "progress_tol": (32, "d"),
    "cycle_tol": (40, "i"),
    "iter_limit": (44, "i"),
    "fval_bound": (48, "d"),
    "eps_prox": (56, "d"),
    "eta_prox": (64, "d"),
    "rho_soft": (72, "d"),
    "rel_subopt": (80, "d"),
    "abs_subopt": (88, "d"),
    "sing_tol": (96, "d"),
    "refactor_tol": (104, "d"),
    "time_limit": (112, "d"),
    "w_soft": (120, "d"),
    "eq_reduction": (128, "i"),
    "presolve": (132, "i"),
}
SETTINGS_SIZE = 136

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

#: DAQPResult (api.h): field → byte offset.
RESULT: dict[str, int] = {
    "x": 0,  # double*
    "lam": 8,  # double*
    "fval": 16,  # double
    "soft_slack": 24,  # double
    "exitflag": 32,  # int
    "iter": 36,  # int
    "nodes": 40,  # int
    "solve_time": 48,  # double [s] (measured in a PROFILING build, as the wheel is)
    "setup_time": 56,  # double [s]
}
RESULT_SIZE = 64

#: DAQPWorkspace (types.h): the fields the adapter reads or writes → byte offset.
WORKSPACE: dict[str, int] = {
    "qp": 0,  # DAQPProblem*
    "n": 8,  # int
    "m": 12,  # int
    "ms": 16,  # int
    "sense": 64,  # int*: constraint states, the working set between solves
    "x": 88,  # double*
    "n_active": 184,  # int
    "iterations": 188,  # int
    "settings": 224,  # DAQPSettings*
    "state": 320,  # int
}
WORKSPACE_SIZE = 328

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
PROBLEM_SENSE_SLOT = PROBLEM["sense"] // 8

# -- the settings struct -------------------------------------------------------------------

_SETTING_DTYPES = {"d": np.float64, "i": np.int32}


def read_setting(buf: np.ndarray, name: str) -> float:
    """DAQPSettings field ``name`` of the struct held in ``buf``."""
    offset, kind = SETTINGS[name]
    return read_field(buf, offset, _SETTING_DTYPES[kind])


def write_setting(buf: np.ndarray, name: str, value: float) -> None:
    """Write DAQPSettings field ``name`` of the struct held in ``buf``."""
    offset, kind = SETTINGS[name]
    write_field(buf, offset, _SETTING_DTYPES[kind], value)
