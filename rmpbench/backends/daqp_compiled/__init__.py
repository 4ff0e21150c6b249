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

Modules: :mod:`.layout` (the pinned build as data: struct field lists, defaults, masks,
exit flags of daqp 0.11.0 on x86-64 / LP64), :mod:`.library` (the pinned library),
:mod:`.state` (the workspace), :mod:`.kernel` (the compiled solve), :mod:`.checks` (the
layouts checked against the loaded library before the adapter is registered).
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import require
from rmpbench.backends.daqp_compiled import kernel as _kernel  # noqa: F401 (registers it)
from rmpbench.backends.daqp_compiled.checks import check_default_settings, check_sizes, check_solve
from rmpbench.backends.daqp_compiled.layout import EXIT_NAMES, INFO_EXITFLAG, NAME
from rmpbench.backends.daqp_compiled.library import LIBRARY
from rmpbench.backends.daqp_compiled.state import DAQP_SPEC, make_state
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.status import Status
from rmpbench.words import Family


def check_library() -> str | None:
    """None when the installed daqp can be called through the pinned layouts, else why not:
    daqp missing, a version not pinned, no shared object or a missing symbol, or a layout
    check failing (the struct sizes, the default settings, a tiny solve)."""
    return LIBRARY.check(check_sizes, check_default_settings, check_solve)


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
