"""DAQP's C solver called from compiled (numba nopython) code: the adapter "daqp-compiled".

DAQP (a dual active-set QP solver) is called through the shared object that the ``daqp``
wheel ships (its Cython extension module exports the C API): no compiler, no Cython and no
Python per solve. The state owns one DAQP workspace per problem size, set up once in Python
with ``setup_daqp_main`` (through ctypes); each solve is then, from compiled code,

- ``daqp_update_ldp(mask, work, problem)``: the new c, bounds and J (masks v, d and M; H only
  when it changed, mask Rinv) are formed into DAQP's LDP, keeping the working set;
- ``daqp_solve(result, work)``: the solve, warm-started from the working set of the
  previous solve (``warm=True``) or from the equality rows alone (``warm=False``: the
  constraint states are reset to their original sense before every solve);

with ``free_daqp_workspace`` / ``free_daqp_ldp`` when the state is garbage-collected. This
mirrors ``daqp.Model`` of the wheel's ``daqp.pyx`` (setup, update with the sense taken from
the workspace, solve).

The problem is posed as DAQP's ``min ½xᵀHx + fᵀx`` s.t. ``blower ≤ [x; Ax] ≤ bupper``: the
first ms = n constraints are the simple bounds lb ≤ x ≤ ub, the m general rows are J x =
rdot with the equality sense (ACTIVE | IMMUTABLE = 5). DAQP states stationarity as
Hx + f + Aᵀλ = 0, so the paper's dual (Hx + c = Jᵀς + ℘⁻ − ℘⁺, eq. (15)) is ς = −λ of the
equality rows.

The struct layouts (:data:`PROBLEM`, :data:`SETTINGS`, :data:`RESULT`, :data:`WORKSPACE`, in
:mod:`.layout`) are pinned to daqp 0.11.0 (its ``types.h`` and ``api.h`` on x86-64 / LP64,
where a C int is 32 bits and a pointer 64) and checked at registration by
:func:`check_library`.
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import installed_version, require, symbol_addresses
from rmpbench.backends.daqp_compiled.checks import check_default_settings, check_solve
from rmpbench.backends.daqp_compiled.kernel import daqp_kernel, exit_status
from rmpbench.backends.daqp_compiled.layout import (
    DEFAULT_SETTINGS,
    EXIT_CONSTRAINED_POINT,
    EXIT_CYCLE,
    EXIT_FEASIBLE,
    EXIT_INFEASIBLE,
    EXIT_ITERLIMIT,
    EXIT_NAMES,
    EXIT_NONCONVEX,
    EXIT_OPTIMAL,
    EXIT_OPTIMAL_INEXACT,
    EXIT_OVERDETERMINED_INITIAL,
    EXIT_SOFT_OPTIMAL,
    EXIT_TIMELIMIT,
    EXIT_UNBOUNDED,
    EXIT_UNSUPPORTED,
    INFO_EXITFLAG,
    NAME,
    PROBLEM,
    PROBLEM_SIZE,
    RESULT,
    RESULT_SIZE,
    SENSE_EQUALITY,
    SETTINGS,
    SETTINGS_SIZE,
    SUPPORTED_VERSIONS,
    SYMBOLS,
    UPDATE_D,
    UPDATE_DATA,
    UPDATE_M,
    UPDATE_RINV,
    UPDATE_SENSE,
    UPDATE_V,
    WORKSPACE,
    WORKSPACE_SIZE,
    read_setting,
)
from rmpbench.backends.daqp_compiled.library import library_path
from rmpbench.backends.daqp_compiled.state import DAQP_SPEC, DaqpState, make_state
from rmpbench.compiled.solver import CompiledSolver, Unavailable
from rmpbench.status import Status
from rmpbench.words import Family

__all__ = [
    "DAQP_SPEC",
    "DEFAULT_SETTINGS",
    "EXIT_CONSTRAINED_POINT",
    "EXIT_CYCLE",
    "EXIT_FEASIBLE",
    "EXIT_INFEASIBLE",
    "EXIT_ITERLIMIT",
    "EXIT_NAMES",
    "EXIT_NONCONVEX",
    "EXIT_OPTIMAL",
    "EXIT_OPTIMAL_INEXACT",
    "EXIT_OVERDETERMINED_INITIAL",
    "EXIT_SOFT_OPTIMAL",
    "EXIT_TIMELIMIT",
    "EXIT_UNBOUNDED",
    "EXIT_UNSUPPORTED",
    "INFO_EXITFLAG",
    "NAME",
    "PROBLEM",
    "PROBLEM_SIZE",
    "RESULT",
    "RESULT_SIZE",
    "SENSE_EQUALITY",
    "SETTINGS",
    "SETTINGS_SIZE",
    "SUPPORTED_VERSIONS",
    "SYMBOLS",
    "UPDATE_D",
    "UPDATE_DATA",
    "UPDATE_M",
    "UPDATE_RINV",
    "UPDATE_SENSE",
    "UPDATE_V",
    "WORKSPACE",
    "WORKSPACE_SIZE",
    "DaqpState",
    "check_library",
    "daqp_kernel",
    "exit_status",
    "make_solver",
    "make_state",
    "read_setting",
]

_read_setting = read_setting  # (its name before the split)

# check_library reads _installed_version, SYMBOLS and DEFAULT_SETTINGS from this module's
# namespace, so that what a test patches here reaches it.


def _installed_version() -> str | None:
    """The installed daqp distribution's version, None when it is not installed."""
    return installed_version("daqp")


def check_library() -> str | None:
    """None when the installed daqp can be called through the pinned layouts, else why not:
    daqp missing, a version not in SUPPORTED_VERSIONS, no shared object or a missing symbol,
    or a layout check failing (the default settings, a tiny solve)."""
    version = _installed_version()
    if version is None:
        return "daqp is not installed"
    if version not in SUPPORTED_VERSIONS:
        return (
            f"daqp {version} is installed; the struct layouts are pinned to "
            f"{', '.join(SUPPORTED_VERSIONS)}"
        )
    try:
        symbol_addresses(library_path(), SYMBOLS)
    except (ImportError, OSError) as exc:
        return f"daqp's shared object cannot be found: {exc}"
    except Unavailable as exc:
        return str(exc)
    return check_default_settings(DEFAULT_SETTINGS) or check_solve()


def _describe(status: Status, iterations: int, info: np.ndarray) -> str:
    flag = info[INFO_EXITFLAG]
    if not np.isfinite(flag):
        return f"{status.label} (no DAQP exit flag)"
    flag = int(flag)
    name = EXIT_NAMES.get(flag, "unknown")
    return f"daqp exit flag {flag} ({name}), {iterations} iterations"


def make_solver() -> CompiledSolver:
    """The registry entry "daqp-compiled" (family "c-library").

    Raises:
        Unavailable: :func:`check_library` gives a reason.
    """
    require(check_library(), f"{NAME}: ")
    return CompiledSolver(NAME, Family.C_LIBRARY, DAQP_SPEC, make_state, _describe)
