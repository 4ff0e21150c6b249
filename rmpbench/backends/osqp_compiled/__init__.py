"""OSQP called from compiled code: the compiled-tier adapter "osqp-compiled".

OSQP's C API is called from numba nopython code through the shared object that the
installed ``osqp`` wheel ships (``osqp/ext_builtin*.so``): no compiler, and no Python per
solve. The problem is the one of :class:`rmpbench.backends.native.OsqpNative`,

    min ½xᵀPx + qᵀx  s.t.  l ≤ A x ≤ u,   P = H (upper triangle), q = c,
    A = [J; I],  l = [ṙ; ζ⁻],  u = [ṙ; ζ⁺]       (the equality rows with l = u = ṙ),

set up once per state with a dense sparsity pattern for A (every entry of J is stored), so
that each solve only sends new values.

C functions used (OSQP 1.0 API, ``osqp_api_functions.h``):

- setup and teardown (Python, once per state): ``osqp_set_default_settings``,
  ``osqp_setup``, ``osqp_cleanup`` (run by ``weakref.finalize`` when the state's memory is
  collected), ``osqp_version`` and ``osqp_get_dimensions`` (checks);
- per solve (compiled): ``osqp_update_data_vec`` (q, l, u), ``osqp_update_data_mat`` (the
  values of A when J changed, and of P when H changed: a state made with a dense H takes
  each QP's H, as the cost form's changes every step),
  ``osqp_warm_start`` or ``osqp_cold_start``, ``osqp_solve``; the answer and the info are
  read from the solver's own ``OSQPSolution`` and ``OSQPInfo`` at pinned offsets.

Pinned version: the ``osqp`` 1.1.3 wheel, which builds the C library of OSQP v1.0.0
(``FetchContent`` of tag v1.0.0 in its CMakeLists.txt) with ``OSQP_USE_LONG`` OFF (OSQPInt is
a 32-bit int), doubles for OSQPFloat, ``OSQP_PACK_SETTINGS`` OFF (natural alignment),
profiling on (OSQP times itself) and Ctrl-C interrupts on (``osqp_solve`` installs and
restores a SIGINT handler on every call). The struct layouts below are those of
``include/public/osqp_api_types.h`` at v1.0.0 (:mod:`.layout`); :func:`check_library`
verifies them against the loaded library (:mod:`.library`, :mod:`.checks`) before the
adapter is registered.

Warm start: U = [x; ς] gives x, the equality multipliers y_eq = −ς (OSQP writes
stationarity as Px + q + Aᵀy = 0, the paper as Hx + c = Jᵀς + ℘⁻ − ℘⁺) and the bound
multipliers from stationarity of the current problem, y_b = Jᵀς − Hx − c (= ℘⁺ − ℘⁻ at the
optimum; warm from a neighbouring optimum this needs a quarter to a third fewer iterations
than y_b = 0 on the rmp and random families). U = 0, or a state made with ``warm=False``,
is a cold start (osqp_cold_start: x = z = y = 0; ρ as adapted by the previous solves stays,
as in OSQP's own interface).

Status: OSQP's status_val is mapped explicitly (:func:`status_of`), and a failing return
code of any call is FAILED. U is written only for solved, solved inaccurate and maximum
iterations, and only when the solution is finite: for the infeasible statuses OSQP's
solution is its OSQP_NAN, which in v1.0.0 is the finite 2143289344.0
(``(OSQPFloat)0x7fc00000UL``), so it is never read.

``state.info``: [0] OSQP's primal residual, [1] its solve time [s] (info->solve_time, the
ADMM iterations; what osqp-native reports), [2] its polish time [s], [3] its status_val, or
−(error code) when a call returned an error.

Caveats of the wheel's build: osqp_solve saves and restores the process's SIGINT handler in
one global, so solves on several threads at once may leave OSQP's handler installed; OSQP
prints errors (and, with polishing on and m = 0, "Polishing not needed") through Python's
stdout with PyGILState_Ensure, which from a worker thread of a parallel region waits for the
GIL the main thread holds. Polishing allocates (PyMem_RawMalloc) on every solve.
"""

from __future__ import annotations

import numpy as np

from rmpbench.backends.c_library import require
from rmpbench.backends.osqp_compiled import kernel as _kernel  # noqa: F401 (registers it)
from rmpbench.backends.osqp_compiled.checks import check_defaults, check_sizes, check_solve
from rmpbench.backends.osqp_compiled.layout import NAME, OSQP_STATUS
from rmpbench.backends.osqp_compiled.library import LIBRARY
from rmpbench.backends.osqp_compiled.state import OSQP_SPEC, OsqpState, setup
from rmpbench.compiled.kernels import INFO_RESIDUAL
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.status import Status
from rmpbench.words import Family


def check_library() -> str | None:
    """None when the installed OSQP is the pinned build, else why not.

    Checks, in order: the osqp package and its version (``layout.SUPPORTED_VERSIONS``), the
    extension module and every symbol the adapter calls, the C library's osqp_version(),
    the pinned struct sizes, that osqp_set_default_settings writes the documented defaults
    at the pinned offsets and nothing past the struct, and a tiny solve (min ½‖x‖² s.t.
    x₁ + x₂ = 1, |x| ≤ 1) whose dimensions, info and solution are read at the pinned offsets.
    """
    return LIBRARY.check(check_sizes, check_defaults, check_solve)


def osqp_state(
    n: int,
    m: int,
    settings: dict,
    H: np.ndarray | None = None,
    warm: bool = True,
) -> OsqpState:
    """Set OSQP up for n variables, m equality rows and H (None: I, never updated; else
    a dense P, updated whenever a QP's H differs).

    Raises:
        Unavailable: the library cannot be loaded.
        ValueError: bad sizes or H, or osqp_setup refused the settings (its message).
    """
    return setup(LIBRARY.open(), n, m, settings, H, warm)


_STATUS_NAMES = {v: k for k, v in OSQP_STATUS.items()}


def _describe(status: Status, iterations: int, info: np.ndarray) -> str:
    code = info[3]
    if not np.isfinite(code):
        return f"{status.label}: no OSQP call made (the problem is not of the state's size)"
    if code < 0:
        return f"{status.label}: an OSQP call returned error {int(-code)}"
    said = _STATUS_NAMES.get(int(code), f"status_val {int(code)}")
    return (
        f"{status.label}: osqp status {said!r} ({iterations} iterations, "
        f"prim_res {info[INFO_RESIDUAL]:.3g})"
    )


def make_solver() -> CompiledSolver:
    """The registry entry "osqp-compiled" (family "c-library").

    Raises:
        Unavailable: the installed OSQP is not the pinned build; the message says why.
    """
    require(check_library(), f"{NAME}: ")
    return CompiledSolver(NAME, Family.C_LIBRARY, OSQP_SPEC, osqp_state, _describe)
