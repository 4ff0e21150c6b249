"""The kernel of daqp-compiled: one solve through DAQP's C API from compiled code.

Per solve, ``daqp_update_ldp(mask, work, problem)`` forms the new c, bounds and J (masks v,
d and M; H only when it changed, mask Rinv) into DAQP's LDP, keeping the working set, and
``daqp_solve(result, work)`` solves, warm-started from the working set of the previous solve
(``warm=True``) or from the equality rows alone (``warm=False``). The kernel is registered
for :class:`~rmpbench.backends.daqp_compiled.state.DaqpState` when this module is imported.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rmpbench.backends.daqp_compiled.layout import (
    EXIT_INFEASIBLE,
    EXIT_ITERLIMIT,
    EXIT_OPTIMAL,
    EXIT_OPTIMAL_INEXACT,
    EXIT_TIMELIMIT,
    INFO_EXITFLAG,
    PROBLEM_SENSE_SLOT,
    RESULT,
    UPDATE_DATA,
    UPDATE_RINV,
    WORKSPACE,
)
from rmpbench.backends.daqp_compiled.state import DaqpState
from rmpbench.compiled.ffi import c_function, load_float64, load_int32, load_int64
from rmpbench.compiled.kernels import INFO_RESIDUAL, INFO_SOLVE_TIME, register_kernel
from rmpbench.status import FAILED_CODE as _FAILED
from rmpbench.status import INACCURATE_CODE as _INACCURATE
from rmpbench.status import INFEASIBLE_CODE as _INFEASIBLE
from rmpbench.status import MAX_ITER_CODE as _MAX_ITER
from rmpbench.status import SOLVED_CODE as _SOLVED

_WS_SENSE = WORKSPACE.offsets["sense"]
_RES_EXITFLAG = RESULT.offsets["exitflag"]  # (an 8-byte slot shared with iter)
_RES_ITER = RESULT.offsets["iter"]
_RES_SOLVE_TIME = RESULT.offsets["solve_time"]

_update_ldp = c_function("i(ipp)")
_solve = c_function("v(pp)")


@njit(inline="always")
def exit_status(flag: int) -> int:
    """The Status value of a DAQP exit flag (of daqp_solve, or of a failed update).

    - OPTIMAL (1) → SOLVED, the only one;
    - INFEASIBLE (−1) → INFEASIBLE: DAQP proved it (an inconsistent dual, a blocking
      constraint that cannot be removed, or bounds with lb > ub at the update);
    - ITERLIMIT (−4) and TIMELIMIT (−7) → MAX_ITER: the budget ran out;
    - OPTIMAL_INEXACT (4) → INACCURATE: DAQP stopped at an optimum found with the rounding
      level as its tolerance, and that point violates a constraint by more than primal_tol;
    - SOFT_OPTIMAL (2), CONSTRAINED_POINT (3), FEASIBLE (5) → FAILED: they belong to soft
      constraints, hierarchies and binaries, none of which the problem has, so seeing one
      means something went wrong (and a soft-optimal point violates a constraint);
    - CYCLE (−2), UNBOUNDED (−3), NONCONVEX (−5), OVERDETERMINED_INITIAL (−6: equality rows
      found dependent and not implied, numerically, which is no proof of infeasibility),
      UNSUPPORTED (−8) and any other value → FAILED.
    """
    if flag == EXIT_OPTIMAL:
        return _SOLVED
    if flag == EXIT_INFEASIBLE:
        return _INFEASIBLE
    if flag == EXIT_ITERLIMIT or flag == EXIT_TIMELIMIT:
        return _MAX_ITER
    if flag == EXIT_OPTIMAL_INEXACT:
        return _INACCURATE
    return _FAILED


@njit(inline="always")
def _send_problem(state, qp):
    """Copy the StepQP into the state's problem data (bounds first, then the equality rows)
    and, in warm mode, the workspace's working set into the problem's sense; the update
    mask (UPDATE_DATA, and UPDATE_RINV when H changed)."""
    n = state.n
    f, bu, bl, A = state.f, state.bupper, state.blower, state.A
    for i in range(n):
        f[i] = qp.c[i]
        bu[i] = qp.ub[i]
        bl[i] = qp.lb[i]
    for r in range(state.m):
        bu[n + r] = qp.rdot[r]
        bl[n + r] = qp.rdot[r]
        for j in range(n):
            A[r, j] = qp.J[r, j]
    mask = UPDATE_DATA
    if not state.h_identity:
        H = state.H
        changed = False
        for i in range(n):
            for j in range(n):
                if H[i, j] != qp.H[i, j]:
                    H[i, j] = qp.H[i, j]
                    changed = True
        if changed:
            mask |= UPDATE_RINV
    if state.warm:
        # the workspace's own constraint states, which hold the working set of the last
        # solve (daqp.pyx's Model.update with sense omitted)
        state.problem_buf[PROBLEM_SENSE_SLOT] = load_int64(state.work + _WS_SENSE)
    # else the problem's sense stays state.sense, the original one (bounds inactive,
    # equality rows 5), which DAQP only reads: copied into the workspace, it resets the
    # working set to the equality rows
    return mask


@njit(inline="always")
def daqp_kernel(state, qp, U):
    """Copy the StepQP into the state's problem data, update DAQP's LDP and solve.

    Writes U = [x; −λ_eq] on SOLVED only (U is left as it was otherwise). Returns
    (Status value, DAQP's iterations), iterations 0 when the update failed.
    """
    mask = _send_problem(state, qp)
    state.info[INFO_RESIDUAL] = np.nan
    state.info[INFO_SOLVE_TIME] = np.nan
    flag = _update_ldp(state.update_fn, (np.int32(mask), state.work, state.problem))
    if flag < 0:
        state.info[INFO_EXITFLAG] = flag
        return np.int64(exit_status(flag)), np.int64(0)
    # exit flag and iterations 0 (FAILED) unless daqp_solve writes them: an early return
    # inside it can never leave the previous solve's OPTIMAL in the result
    state.result_buf[_RES_EXITFLAG // 8] = 0
    _solve(state.solve_fn, (state.result, state.work))
    exitflag = load_int32(state.result + _RES_EXITFLAG)
    iterations = load_int32(state.result + _RES_ITER)
    seconds = load_float64(state.result + _RES_SOLVE_TIME)
    state.info[INFO_EXITFLAG] = exitflag
    if seconds > 0.0:
        state.info[INFO_SOLVE_TIME] = seconds
    status = exit_status(exitflag)
    if status == _SOLVED:
        n, x, lam = state.n, state.x, state.lam
        for i in range(n):
            U[i] = x[i]
        for r in range(state.m):
            U[n + r] = -lam[n + r]
    return np.int64(status), np.int64(iterations)


register_kernel(DaqpState, daqp_kernel)
