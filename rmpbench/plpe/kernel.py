"""The six PLPE methods as compiled-tier kernels (see :mod:`rmpbench.compiled.kernels`).

Each method has its own state class, a subclass of :class:`PLPEState`, and its own kernel
made from the one iteration core with its rule (the table
:data:`rmpbench.plpe.methods.RULES`): each method is compiled on its own, with its rule
inlined, and nothing is decided per iteration.
"""

from __future__ import annotations

import sys
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SIZE, register_kernel
from rmpbench.plpe.blocks import workspace
from rmpbench.plpe.core import factor_status, iteration
from rmpbench.plpe.methods import NEEDS_INVERSE, NEEDS_IPM_INVERSE, RULES
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import SOLVED_CODE as _SOLVED


class PLPEState(NamedTuple):
    """Settings and workspace of one PLPE method for problems of one size.

    Attributes:
        tol: stop at ‖e(U)‖₂ ≤ tol (Algorithm 1); max_iter: iteration cap.
        omega: ω, the finite stand-in for +∞ on the dual box (eq. (18)).
        rcond: pivot ratio under which S = J H⁻¹ Jᵀ counts as singular.
        h_identity: H = I (the RMP scheme; then the class is PLPEState_<method>, whose
            kernel skips every product with H), else any H (PLPEState_<method>_H).
        warm: start from U as given (else from U = 0 at every solve).
        F: factor workspace (6, n+m, n+m); V: five vectors (n+m,).
        trace: receives ‖e(U_k)‖₂ per iteration up to its length (empty: off).
        info: info[0] = ‖e(U)‖₂ at exit.
    """

    tol: float
    max_iter: int
    omega: float
    rcond: float
    h_identity: bool
    warm: bool
    F: np.ndarray
    V: tuple
    trace: np.ndarray
    info: np.ndarray


def plpe_kernel(rule, need_minv: bool, need_ipm_inv: bool, h_identity: bool):
    """The kernel of the method with (Q, ρ) rule ``rule``: factorise (M⁻¹'s factors with
    ``need_minv``, (I+M)⁻¹'s with ``need_ipm_inv``), then iterate from U (eqs. (21)-(27)).

    The rule, the factors and ``h_identity`` (H = I, the RMP scheme, with H folded away)
    are compile-time constants of the kernel.
    """
    iterate = iteration(rule)

    @njit(inline="always")
    def kernel(state, qp, U):
        if state.F.shape[1] != U.shape[0] or qp.c.shape[0] + qp.rdot.shape[0] != U.shape[0]:
            return _FAILED, 0
        if not state.warm:
            U[:] = 0.0
        status = factor_status(
            qp.H, qp.J, state.F, state.V[0], state.rcond, h_identity, need_minv, need_ipm_inv
        )
        if status != _SOLVED:
            state.info[INFO_RESIDUAL] = np.inf
            return status, 0
        status, iterations, res = iterate(state, qp, U, h_identity)
        state.info[INFO_RESIDUAL] = res
        return status, iterations

    return kernel


#: (method name, H = I) → its state class.
STATE_CLASSES: dict[tuple[str, bool], type] = {}


def register_method(
    name: str, rule, *, module: str, need_minv: bool, need_ipm_inv: bool = False
) -> None:
    """Make ``name`` a PLPE method with (Q, ρ) rule ``rule``: two state classes of its own,
    ``PLPEState_<name>`` (H = I, the RMP scheme) and ``PLPEState_<name>_H`` (any H), in the
    module named ``module`` (where pickle, and so numba's cache, finds them), each with the
    kernel :func:`plpe_kernel` makes for it. Each is compiled only where it is used."""
    for h_identity, suffix in ((True, ""), (False, "_H")):
        cls = type(f"PLPEState_{name}{suffix}", (PLPEState,), {"__slots__": ()})
        cls.__module__ = module
        cls.__doc__ = f"The state of PLPE method {name} ({'H = I' if h_identity else 'any H'})."
        setattr(sys.modules[module], cls.__name__, cls)
        register_kernel(cls, plpe_kernel(rule, need_minv, need_ipm_inv, h_identity))
        STATE_CLASSES[name, h_identity] = cls


for _name, _rule in RULES.items():
    register_method(
        _name,
        _rule,
        module=__name__,
        need_minv=_name in NEEDS_INVERSE,
        need_ipm_inv=_name in NEEDS_IPM_INVERSE,
    )


def plpe_state(
    method: str,
    n: int,
    m: int,
    settings: dict[str, Any],
    *,
    h_identity: bool = True,
    trace: np.ndarray | None = None,
    warm: bool = True,
) -> PLPEState:
    """A state for ``method`` on n variables and m equality rows under ``settings``."""
    F, V = workspace(n, m)
    return STATE_CLASSES[method, bool(h_identity)](
        tol=float(settings["tol"]),
        max_iter=int(settings["max_iter"]),
        omega=float(settings["omega"]),
        rcond=float(settings["rcond"]),
        h_identity=bool(h_identity),
        warm=bool(warm),
        F=F,
        V=V,
        trace=np.zeros(0) if trace is None else trace,
        info=np.full(INFO_SIZE, np.nan),
    )
