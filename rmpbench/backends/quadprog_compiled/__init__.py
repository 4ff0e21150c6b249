"""quadprog's Goldfarb–Idnani routine as a compiled-tier kernel ("quadprog-compiled").

The ``quadprog`` wheel exports the C routine ``qpgen2_`` (quadprog/solve.QP.c) from its
extension module. This adapter calls it from numba nopython code at an address read at run
time (see :mod:`rmpbench.compiled.ffi`): no compiler, no Python per solve. quadprog is
GPL-licensed; it is only in rmpbench's optional ``gpl`` extra and never required: without
it (or with a version whose routine was not checked) :func:`make_solver` raises
:class:`rmpbench.compiled.solver.Unavailable`.

The C routine (quadprog 0.1.11-0.1.14; identical source in all four)::

    int qpgen2_(double *G, double *av, int n, double *xv, double *lagr, double *obj,
                double *C, double *bv, int q, int meq, int *iact, int *nact, int *iter,
                double *work, int factorized)

solves min ½xᵀGx − avᵀx s.t. Cᵀx ≥ bv with the first meq rows equalities. G and C are
column-major (Fortran) n×n and n×q arrays; the scalars n, q, meq and factorized are passed
by value, the outputs (obj, nact, iter) by pointer. It returns 0 (solved), 1 (constraints
inconsistent: the dual is unbounded) or 2 (G not positive definite). It overwrites G (with
the active-set factor) and av (with the unconstrained minimiser); it only reads C and bv.
With ``factorized`` ≠ 0, G holds R⁻¹ instead of G, where G = RᵀR and R is upper
triangular. (quadprog ≤ 0.1.9 exported the f2c'd Fortran routine of another signature,
every argument by pointer; 0.1.10 has this signature but loops forever on some problems,
fixed in 0.1.11.)

rmpbench's QP, min ½xᵀHx + cᵀx s.t. Jx = rdot, lb ≤ x ≤ ub, is passed as G = H, av = −c,
C = [Jᵀ, I, −I], bv = [rdot, lb, −ub], meq = m. quadprog's multipliers λ ≥ 0 (on the
inequalities) satisfy Gx − av = Cλ, i.e. Hx + c = Jᵀλ[:m] + λ[m:m+n] − λ[m+n:], so the
paper's equality multiplier ς of eq. (15) is +λ[:m].

quadprog keeps no working set between calls; "warm" (the default) means the workspace kept:
R⁻¹ of the state's fixed H (I in the RMP scheme) is computed once, when the state is made, by
qpgen2_ itself, and passed with factorized = 1; the arrays are reused. Cold (warm=False)
passes H and lets qpgen2_ factorise it at every solve. The warm start U is not used.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rmpbench.backends.c_library import installed_version as _distribution_version
from rmpbench.backends.c_library import require
from rmpbench.backends.quadprog_compiled.kernel import quadprog_kernel
from rmpbench.backends.quadprog_compiled.qpgen2 import (
    SYMBOL,
    call_qpgen2,
    inverse_factor,
    qpgen2_address,
    raw_solve,
    work_length,
)
from rmpbench.backends.quadprog_compiled.state import QuadprogState, describe, quadprog_state
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.settings import SettingSpec
from rmpbench.words import Family

__all__ = [
    "FAMILY",
    "NAME",
    "SPEC",
    "SUPPORTED_VERSIONS",
    "SYMBOL",
    "QuadprogState",
    "call_qpgen2",
    "check_library",
    "describe",
    "installed_version",
    "inverse_factor",
    "make_solver",
    "qpgen2_address",
    "quadprog_kernel",
    "quadprog_state",
    "raw_solve",
    "work_length",
]

#: quadprog versions whose qpgen2_ (signature and meaning of every argument) was checked.
SUPPORTED_VERSIONS: tuple[str, ...] = ("0.1.11", "0.1.12", "0.1.13", "0.1.14")

#: Registry name and family.
NAME = "quadprog-compiled"
FAMILY = Family.C_LIBRARY

#: quadprog takes no settings.
SPEC: dict[str, SettingSpec] = {}

# check_library reads installed_version and the _SANITY_ answers from this module's
# namespace, so that what a test patches here reaches it.


def installed_version() -> str | None:
    """The installed quadprog's version, None when it is not installed."""
    return _distribution_version("quadprog")


#: The sanity QP: min ½(4x₁² + x₂²) − 8x₁ s.t. x₁ + x₂ = 1, −x₁ ≥ −0.75.
_SANITY_G = np.diag([4.0, 1.0])
_SANITY_RINV = np.diag([0.5, 1.0])
_SANITY_A = np.array([8.0, 0.0])
_SANITY_C = np.array([[1.0, -1.0], [1.0, 0.0]])
_SANITY_B = np.array([1.0, -0.75])
_SANITY_X = np.array([0.75, 0.25])
_SANITY_LAGR = np.array([0.25, 5.25])
_SANITY_OBJ = -4.84375


def _sanity(address: int) -> str | None:
    """None when qpgen2_ at ``address`` solves the sanity QP (from H and from R⁻¹) to its
    known answer and finds an infeasible one infeasible, else what it gave."""
    for fac, G in ((0, _SANITY_G), (1, _SANITY_RINV)):
        code, x, lagr, obj, _ = raw_solve(address, G, _SANITY_A, _SANITY_C, _SANITY_B, 1, fac=fac)
        ok = (
            code == 0
            and np.allclose(x, _SANITY_X, rtol=0, atol=1e-12)
            and np.allclose(lagr, _SANITY_LAGR, rtol=0, atol=1e-12)
            and math.isclose(obj, _SANITY_OBJ, rel_tol=0, abs_tol=1e-12)
        )
        if not ok:
            return (
                f"{SYMBOL} (factorized={fac}) gave code {code}, x = {x}, λ = {lagr}, obj = {obj}"
                f" on a QP whose answer is x = {_SANITY_X}, λ = {_SANITY_LAGR}, obj = {_SANITY_OBJ}"
            )
    # x₁ + x₂ = 5 with x ≤ 1: no solution, return value 1
    C = np.array([[1.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    code, *_ = raw_solve(address, np.eye(2), np.zeros(2), C, np.array([5.0, -1.0, -1.0]), 1)
    if code != 1:
        return f"{SYMBOL} returned {code}, not 1, on an infeasible QP"
    return None


def check_library() -> str | None:
    """None when quadprog's qpgen2_ can serve this adapter, else why it cannot: quadprog not
    installed, a version not in SUPPORTED_VERSIONS, no symbol qpgen2_, or a wrong answer on a
    tiny QP of known solution."""
    version = installed_version()
    if version is None:
        return "quadprog is not installed (it is in the optional 'gpl' extra: rmpbench[gpl])"
    if version not in SUPPORTED_VERSIONS:
        return (
            f"quadprog {version} is not a supported version ({', '.join(SUPPORTED_VERSIONS)}):"
            f" its {SYMBOL} was not checked"
        )
    try:
        address = qpgen2_address()
    except (ImportError, OSError, AttributeError) as exc:
        return f"quadprog {version}: {SYMBOL} not found ({type(exc).__name__}: {exc})"
    if not address:
        return f"quadprog {version}: {SYMBOL} has address 0"
    return _sanity(address)


# -- the registry entry -------------------------------------------------------------------


def make_solver() -> CompiledSolver:
    """The registry entry "quadprog-compiled" (family "c-library").

    Raises:
        Unavailable: quadprog is missing, of an unchecked version, or its qpgen2_ fails the
            check (the message says which; see :func:`check_library`).
    """
    require(check_library(), f"{NAME}: ")
    address = qpgen2_address()

    def make_state(
        n: int, m: int, settings: dict[str, Any], H: np.ndarray | None = None, warm: bool = True
    ) -> QuadprogState:
        if settings:
            raise ValueError(f"{NAME}: takes no settings, got {', '.join(map(repr, settings))}")
        return quadprog_state(address, n, m, H=H, warm=warm)

    return CompiledSolver(NAME, FAMILY, SPEC, make_state, describe)
