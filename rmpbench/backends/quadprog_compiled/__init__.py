"""quadprog's Goldfarb–Idnani routine as a compiled-tier kernel ("quadprog-compiled").

The ``quadprog`` wheel exports the C routine ``qpgen2_`` (quadprog/solve.QP.c) from its
extension module. This adapter calls it from numba nopython code at an address read at run
time (see :mod:`rmpbench.compiled.ffi`): no compiler, no Python per solve. quadprog is
GPL-licensed; it is only in rmpbench's optional ``gpl`` extra and never required: without
it (or with a version whose routine was not checked) :func:`make_solver` raises
:class:`rmpbench.compiled.solver.Unavailable`. Modules: :mod:`.qpgen2` (the pinned library
and the call), :mod:`.state`, :mod:`.kernel`, :mod:`.checks`.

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

from typing import Any

import numpy as np

from rmpbench.backends.c_library import require
from rmpbench.backends.quadprog_compiled import kernel as _kernel  # noqa: F401 (registers it)
from rmpbench.backends.quadprog_compiled.checks import check_routine
from rmpbench.backends.quadprog_compiled.qpgen2 import LIBRARY, NAME, SYMBOL
from rmpbench.backends.quadprog_compiled.state import QuadprogState, describe, quadprog_state
from rmpbench.compiled.solver import CompiledSolver
from rmpbench.settings import SettingSpec
from rmpbench.words import Family

#: quadprog takes no settings.
SPEC: dict[str, SettingSpec] = {}


def check_library() -> str | None:
    """None when quadprog's qpgen2_ can serve this adapter, else why it cannot: quadprog not
    installed, a version whose qpgen2_ was not checked, no symbol qpgen2_, or a wrong answer
    on a tiny QP of known solution."""
    return LIBRARY.check(check_routine)


def make_solver() -> CompiledSolver:
    """The registry entry "quadprog-compiled" (family "c-library").

    Raises:
        Unavailable: quadprog is missing, of an unchecked version, or its qpgen2_ fails the
            check (the message says which; see :func:`check_library`).
    """
    require(check_library(), f"{NAME}: ")
    address = LIBRARY.open().address[SYMBOL]

    def make_state(
        n: int, m: int, settings: dict[str, Any], H: np.ndarray | None = None, warm: bool = True
    ) -> QuadprogState:
        return quadprog_state(address, n, m, H=H, warm=warm)

    return CompiledSolver(NAME, Family.C_LIBRARY, SPEC, make_state, describe)
