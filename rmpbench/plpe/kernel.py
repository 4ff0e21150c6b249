"""The six PLPE methods as compiled-tier kernels (see :mod:`rmpbench.compiled.kernels`).

The six methods share two state classes, ``PLPEState_paper`` (H = I, the RMP scheme) and
``PLPEState_paper_H`` (any H), and one kernel. The kernel factorises what the state's
method needs, then runs that method's own loop: the one iteration core with the method's
rule inlined (the table :data:`rmpbench.plpe.methods.RULES`), one loop per method in the
machine code. The method is chosen once per solve, by the state's ``method`` code, and
nothing is decided per iteration. Sharing the class is what lets numba compile the closed
loop and the stream pass once for all six methods instead of once per method.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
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
        method: the method's code in its set of methods (its index in the set's rules).
        need_minv, need_ipm_inv: whether the method's rule applies M⁻¹ (the factors of
            S = J H⁻¹ Jᵀ) and (I+M)⁻¹ (those of K = I + J (I+H)⁻¹ Jᵀ).
        tol: stop at ‖e(U)‖₂ ≤ tol (Algorithm 1); max_iter: iteration cap.
        omega: ω, the finite stand-in for +∞ on the dual box (eq. (18)).
        rcond: pivot ratio under which S = J H⁻¹ Jᵀ counts as singular.
        h_identity: H = I (the RMP scheme; then the class is PLPEState_<set>, whose
            kernel skips every product with H), else any H (PLPEState_<set>_H).
        warm: start from U as given (else from U = 0 at every solve).
        F: factor workspace (6, n+m, n+m); V: five vectors (n+m,).
        trace: receives ‖e(U_k)‖₂ per iteration up to its length (empty: off).
        info: info[0] = ‖e(U)‖₂ at exit.
    """

    method: int
    need_minv: bool
    need_ipm_inv: bool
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


def _dispatch(iterates: tuple[Callable, ...]) -> Callable:
    """``run(code, state, qp, U, h_identity)``: the loop ``iterates[code]`` (each inlined;
    a chain of branches taken once per solve)."""
    first = iterates[0]
    if len(iterates) == 1:

        @njit(inline="always")
        def last(code, state, qp, U, h_identity):
            return first(state, qp, U, h_identity)

        return last
    rest = _dispatch(iterates[1:])

    @njit(inline="always")
    def run(code, state, qp, U, h_identity):
        if code == 0:
            return first(state, qp, U, h_identity)
        return rest(code - 1, state, qp, U, h_identity)

    return run


def plpe_kernel(rules: tuple[Callable, ...], h_identity: bool) -> Callable:
    """The kernel of a set of methods with (Q, ρ) rules ``rules``: factorise what the
    state's method needs (M⁻¹'s factors, (I+M)⁻¹'s), then iterate from U with the rule
    ``rules[state.method]`` (eqs. (21)-(27)).

    ``h_identity`` (H = I, the RMP scheme, with H folded away) is a compile-time constant
    of the kernel, and each rule has its own loop.
    """
    run = _dispatch(tuple(iteration(rule) for rule in rules))

    @njit(inline="always")
    def kernel(state, qp, U):
        if state.F.shape[1] != U.shape[0] or qp.c.shape[0] + qp.rdot.shape[0] != U.shape[0]:
            return _FAILED, 0
        if not state.warm:
            U[:] = 0.0
        status = factor_status(
            qp.H,
            qp.J,
            state.F,
            state.V[0],
            state.rcond,
            h_identity,
            state.need_minv,
            state.need_ipm_inv,
        )
        if status != _SOLVED:
            state.info[INFO_RESIDUAL] = np.inf
            return status, 0
        status, iterations, res = run(state.method, state, qp, U, h_identity)
        state.info[INFO_RESIDUAL] = res
        return status, iterations

    return kernel


class MethodClass(NamedTuple):
    """Where a PLPE method's states come from: the class, the method's code in it, and
    which factors its rule needs (M⁻¹'s, (I+M)⁻¹'s)."""

    state_class: type
    code: int
    need_minv: bool
    need_ipm_inv: bool


#: (method name, H = I) → its state class and code.
STATE_CLASSES: dict[tuple[str, bool], MethodClass] = {}


def register_methods(
    set_name: str,
    rules: dict[str, Callable],
    *,
    module: str,
    need_minv: frozenset[str],
    need_ipm_inv: frozenset[str] = frozenset(),
) -> None:
    """Make each of ``rules`` (name → (Q, ρ) rule) a PLPE method. The set shares two state
    classes, ``PLPEState_<set_name>`` (H = I, the RMP scheme) and
    ``PLPEState_<set_name>_H`` (any H), in the module named ``module`` (where pickle, and
    so numba's cache, finds them), each with the kernel :func:`plpe_kernel` makes for the
    set. Each is compiled only where it is used, once for the whole set.
    ``need_minv``, ``need_ipm_inv``: the names whose rule applies M⁻¹, (I+M)⁻¹."""
    for h_identity, suffix in ((True, ""), (False, "_H")):
        cls = type(f"PLPEState_{set_name}{suffix}", (PLPEState,), {"__slots__": ()})
        cls.__module__ = module
        cls.__doc__ = (
            f"The state of the PLPE methods {', '.join(rules)} "
            f"({'H = I' if h_identity else 'any H'})."
        )
        setattr(sys.modules[module], cls.__name__, cls)
        register_kernel(cls, plpe_kernel(tuple(rules.values()), h_identity))
        for code, name in enumerate(rules):
            STATE_CLASSES[name, h_identity] = MethodClass(
                cls, code, name in need_minv, name in need_ipm_inv
            )


def method_group(method: str) -> str:
    """The name of the state class ``method`` shares with its set: its compile group
    (:attr:`rmpbench.compiled.solver.CompiledSolver.compile_group`)."""
    return STATE_CLASSES[method, True].state_class.__name__


register_methods(
    "paper", RULES, module=__name__, need_minv=NEEDS_INVERSE, need_ipm_inv=NEEDS_IPM_INVERSE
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
    where = STATE_CLASSES[method, bool(h_identity)]
    return where.state_class(
        method=where.code,
        need_minv=where.need_minv,
        need_ipm_inv=where.need_ipm_inv,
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
