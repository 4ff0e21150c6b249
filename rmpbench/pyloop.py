"""The closed loop driven from Python: one ``solve_qp`` call per step (the python-api tier).

Kinematics and the scheme run compiled (:func:`rmpbench.scheme.build_step`, as in the
compiled loop); the solve is a call through :func:`rmpbench.registry.solve_qp`, so the
time of a step includes the Python around it. The step's wall time is recorded, and the
solver's own solve time beside it where the solver reports one (the solver-internal tier).
"""

from __future__ import annotations

import time

import numpy as np

from rmpbench.compiled.bundles import LoopOutput, RobotBundle, SchemeBundle, step_buffers
from rmpbench.problem import QP
from rmpbench.registry import solve_qp
from rmpbench.scheme import build_step
from rmpbench.status import Status
from rmpbench.words import Clock


def python_loop(
    robot: RobotBundle,
    scheme: SchemeBundle,
    solver: str,
    r_d: np.ndarray,
    rdot_d: np.ndarray,
    out: LoopOutput,
    internal_s: np.ndarray,
    dual_out: np.ndarray,
    *,
    preset: str,
    settings: dict,
    time_limit: float | None,
    clocks: set[str] | None = None,
    budget_ns: int = 0,
) -> tuple[str, int]:
    """Run the loop of :func:`rmpbench.compiled.loop.closed_loop` with ``solver`` called
    from Python each step. ``internal_s`` (N,) receives the solver's solve time [s] (NaN
    where it has none), ``clocks`` (if given) whose clock each was
    (:class:`rmpbench.words.Clock`), ``dual_out`` (N, m_eq) the equality multiplier ς of
    each step's answer (NaN where none; m_eq: m, 0 in the cost form), for the check after
    the loop (:mod:`rmpbench.verify`). Steps after ``time_limit`` [s] are NOT_RUN and hold still.
    The loop acts on the solver's own verdict, as the compiled loop does. It stops before
    the first step that starts ``budget_ns`` [ns; 0: none] or more after the first step
    ended (the first call may compile; no step NOT_RUN). Returns (the first failure's
    message or ""; the steps run)."""
    N = r_d.shape[0] - 1
    n, m = robot.q0.shape[0], r_d.shape[1]
    m_eq = 0 if scheme.cost else m  # the QP's equality rows
    (qp_arrays, jac), pos, work = step_buffers(n, m, m_eq), np.zeros(m), np.zeros((n + 4, 6))
    out.theta[0] = robot.q0
    previous, message, start, deadline = None, "", time.perf_counter(), 0
    for k in range(N + 1):
        build_step(robot, scheme, out.theta[k], r_d[k], rdot_d[k], qp_arrays, pos, work, jac)
        out.r_actual[k] = pos
        if k == N:
            break
        if k == 1 and budget_ns:
            deadline = time.monotonic_ns() + budget_ns
        if budget_ns and k > 0 and time.monotonic_ns() >= deadline:
            return message, k
        if time_limit is not None and time.perf_counter() - start > time_limit:
            _hold_still(robot, scheme, r_d, rdot_d, out, k, (qp_arrays, pos, work, jac))
            message = f"time limit of {time_limit:g} s reached at step {k} of {N}"
            break
        qp = QP(*(a.copy() for a in qp_arrays))
        sol = solve_qp(solver, qp, preset=preset, warm_start=previous, verify=False, **settings)
        _record(sol, k, out, internal_s, clocks)
        if sol.solved and sol.x is not None:
            out.theta_dot[k] = sol.x
            if sol.dual is not None and np.shape(sol.dual) == (m_eq,):
                dual_out[k] = sol.dual
            previous = sol
        else:
            out.theta_dot[k] = 0.0
            message = message or f"step {k}: {sol.status.label}: {sol.message}"
        out.theta[k + 1] = out.theta[k] + scheme.tau * out.theta_dot[k]
    return message, N


def _record(sol, k: int, out: LoopOutput, internal_s: np.ndarray, clocks: set | None) -> None:
    """Step k's times, status and iterations from its Solution ``sol``."""
    out.step_ns[k] = round(sol.wall_time * 1e9)  # the solver's call, not rmpbench's checks
    internal_s[k] = np.nan if sol.solve_time is None else sol.solve_time
    if clocks is not None and sol.solve_time is not None:  # whose clock that time is
        clocks.add(sol.clock or Clock.WRAPPER)
    out.status[k] = sol.status
    out.iterations[k] = -1 if sol.iterations is None else sol.iterations


def _hold_still(robot, scheme, r_d, rdot_d, out, k: int, scratch) -> None:
    """Steps k.. of a loop stopped at its time limit: NOT_RUN, θ held at θ_k."""
    N = r_d.shape[0] - 1
    qp_arrays, pos, work, jac = scratch
    out.status[k:] = Status.NOT_RUN
    out.theta[k + 1 :] = out.theta[k]
    build_step(robot, scheme, out.theta[N], r_d[N], rdot_d[N], qp_arrays, pos, work, jac)
    out.r_actual[k + 1 :] = pos
