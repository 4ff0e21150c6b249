"""The one compiled closed loop and the compiled passes over a stream of QPs.

Each is written once and calls the solver's kernel through
:func:`rmpbench.compiled.kernels.solve`: one source serves the six PLPE methods and the
compiled-tier adapters of off-the-shelf solvers alike, and numba compiles (and caches) one
specialisation per state class, with the kernel's machine code inlined. Both are compiled
with the same flags (``nogil``, ``_nrt=False``), so that one compiled kernel per state class
serves both.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import get_num_threads, njit

from rmpbench.compiled.bundles import StepQP
from rmpbench.compiled.ffi import now_ns
from rmpbench.compiled.kernels import INFO_SOLVE_TIME, solve
from rmpbench.scheme import build_step
from rmpbench.status import (
    SOLVED_CODE as _SOLVED,
)

#: A loop or pass with a budget reads the clock before every BUDGET_EVERY-th step
#: (a power of two): it stops within BUDGET_EVERY − 1 steps past its deadline. The budget
#: starts when the compiled code does, so a compile or a cache load never spends it.
BUDGET_EVERY = 32


@njit(cache=True, inline="always")
def past_deadline(k: int, budget_clock: int, deadline: int, timespec: np.ndarray) -> bool:
    """Whether step ``k`` (> 0, a multiple of BUDGET_EVERY) starts past ``deadline`` [ns
    of CLOCK_MONOTONIC, read through clock_gettime at ``budget_clock``]; 0: no deadline."""
    if deadline == 0 or k == 0 or (k & (BUDGET_EVERY - 1)) != 0:
        return False
    return now_ns(budget_clock, timespec) >= deadline


@njit(cache=True, nogil=True, _nrt=False)
def _closed_loop_cached(
    robot, scheme, state, r_d, rdot_d, out, work, clock, budget_clock, budget_ns
):
    """Track r_d in closed loop: per step FK, Jacobian, the QP (eqs. (9)-(13), or the cost
    form of :mod:`rmpbench.task`), the solve and the Euler step θ_{k+1} = θ_k + τθ̇_k, all
    compiled, with no Python per step. Each step warm-starts from the previous step's answer
    U; a step that is not solved holds still (θ̇ = 0), the next starts from the last solved U.

    ``robot``: RobotBundle; ``scheme``: SchemeBundle; ``state``: a registered solver state;
    ``r_d``, ``rdot_d``: r_d(t_k) [m] and ṙ_d(t_k) [m/s], (N+1, m); ``out``: LoopOutput of N
    steps, written; ``work``: LoopWork (scratch); ``clock``: address of clock_gettime to time
    each solve into out.step_ns, or 0 (untimed); ``budget_clock``, ``budget_ns``: stop
    before the first step k (a multiple of BUDGET_EVERY) that starts ``budget_ns`` [ns] or
    more after the loop began (CLOCK_MONOTONIC through clock_gettime at ``budget_clock``);
    0: run every step. The clock is read every BUDGET_EVERY steps only, so an untimed loop
    stays untimed per step. Returns the steps run: N, or the k it stopped before (records
    past k are left as given).
    """
    deadline = 0 if budget_ns <= 0 else now_ns(budget_clock, work.timespec) + budget_ns
    n = robot.q0.shape[0]
    m = r_d.shape[1]  # the task's axes
    m_eq = work.qp.J.shape[0]  # the QP's equality rows: m, or 0 in the cost form
    N = r_d.shape[0] - 1
    qp = work.qp
    th = work.theta
    U = work.U
    U_good = work.U_good
    for i in range(n + m_eq):
        U[i] = 0.0
        U_good[i] = 0.0
    for i in range(n):
        out.theta[0, i] = robot.q0[i]
    for k in range(N + 1):
        for i in range(n):
            th[i] = out.theta[k, i]
        for r in range(m):
            work.r[r] = r_d[k, r]
            work.rdot[r] = rdot_d[k, r]
        build_step(robot, scheme, th, work.r, work.rdot, qp, work.pos, work.fk, work.jac)
        for r in range(m):
            out.r_actual[k, r] = work.pos[r]
        if k == N or past_deadline(k, budget_clock, deadline, work.timespec):
            return k
        t0 = now_ns(clock, work.timespec) if clock != 0 else 0
        status, iterations = solve(state, qp, U)
        if clock != 0:
            out.step_ns[k] = now_ns(clock, work.timespec) - t0
        out.status[k] = status
        out.iterations[k] = iterations
        solved = status == _SOLVED
        for i in range(n + m_eq):
            if solved:
                U_good[i] = U[i]
            else:
                U[i] = U_good[i]
        for i in range(n):
            out.theta_dot[k, i] = U[i] if solved else 0.0
            out.theta[k + 1, i] = th[i] + scheme.tau * out.theta_dot[k, i]
    return N


@njit(cache=True, nogil=True, _nrt=False)
def _solve_sequence_cached(state, qps, records, warm, clock, Uk, ts, budget_clock, budget_ns):
    """Solve the stacked QPs k = 0..K−1 in order: ``qps`` holds StepQP's six fields, each
    stacked (K, …); ``records`` (U, status, iterations, step_ns, internal) receives them.

    ``warm``: problem k starts from problem k−1's answer when that one was solved, else
    (and always without ``warm``) from U[k] as given. U[k] receives answer k; status,
    iterations, the solver's own solve time [s] (internal, NaN where it has none) and,
    with a clock address, the kernel's time [ns] (step_ns) are written per problem.
    ``Uk`` (n+m,) and ``ts`` (2, int64) are scratch (the pass allocates nothing).
    ``budget_clock``, ``budget_ns``: as in :func:`_closed_loop_cached`; returns the problems
    solved (K, or the k it stopped before).
    """
    H, c, J, rdot, lb, ub = qps
    U, status, iterations, step_ns, internal = records
    deadline = 0 if budget_ns <= 0 else now_ns(budget_clock, ts) + budget_ns
    K, n = c.shape
    m = rdot.shape[1]
    for k in range(K):
        if past_deadline(k, budget_clock, deadline, ts):
            return k
        if k == 0 or not (warm and status[k - 1] == _SOLVED):
            for i in range(n + m):
                Uk[i] = U[k, i]
        qp = StepQP(H[k], c[k], J[k], rdot[k], lb[k], ub[k])
        t0 = now_ns(clock, ts) if clock != 0 else 0
        st, it = solve(state, qp, Uk)
        if clock != 0:
            step_ns[k] = now_ns(clock, ts) - t0
        status[k] = st
        iterations[k] = it
        internal[k] = state.info[INFO_SOLVE_TIME]
        for i in range(n + m):
            U[k, i] = Uk[i]
    return K


#: Uncached twins of the cached entries, compiled on first use, for state classes from
#: outside the package: numba's on-disk index of a cached function lists every
#: specialisation, and a process that cannot import a plug-in's state class (another
#: worker, another run) would fail to load the index that names it.
_UNCACHED: dict = {}


def _entry(cached, state):
    """``cached`` for the package's own state classes, else its uncached twin."""
    if type(state).__module__.split(".")[0] == "rmpbench":
        return cached
    twin = _UNCACHED.get(cached)
    if twin is None:
        twin = _UNCACHED[cached] = njit(cache=False, nogil=True, _nrt=False)(cached.py_func)
    return twin


def closed_loop(
    robot, scheme, state, r_d, rdot_d, out, work, clock, budget_clock: int = 0, budget_ns: int = 0
) -> int:
    """The compiled closed loop (see :func:`_closed_loop_cached`), cached on disk for the
    package's solver states and compiled per process for a plug-in's; the steps run."""
    loop = _entry(_closed_loop_cached, state)
    return int(loop(robot, scheme, state, r_d, rdot_d, out, work, clock, budget_clock, budget_ns))


def solve_sequence(
    state,
    H,
    c,
    J,
    rdot,
    lb,
    ub,
    U,
    status,
    iterations,
    step_ns,
    internal,
    warm,
    clock,
    budget_clock: int = 0,
    budget_ns: int = 0,
) -> int:
    """The compiled pass over stacked QPs (see :func:`_solve_sequence_cached`), cached on
    disk for the package's solver states and compiled per process for a plug-in's; the
    problems solved."""
    run = _entry(_solve_sequence_cached, state)
    qps = (H, c, J, rdot, lb, ub)
    records = (U, status, iterations, step_ns, internal)
    # scratch for the pass, which runs without reference counting (allocates nothing)
    Uk = np.zeros(c.shape[1] + rdot.shape[1])
    ts = np.zeros(2, dtype=np.int64)
    return int(run(state, qps, records, warm, clock, Uk, ts, budget_clock, budget_ns))


def solve_parallel(states, H, c, J, rdot, lb, ub, U, status, iterations) -> None:
    """Solve every stacked QP from its own U[k] (cold when zero) on ``len(states)`` threads:
    thread j runs :func:`solve_sequence` (compiled, without the GIL) with ``states[j]`` on
    the j-th contiguous chunk, so a batch is the serial pass, cached, on every core."""
    K = c.shape[0]
    chunks = len(states)
    bounds = [(j * K // chunks, (j + 1) * K // chunks) for j in range(chunks)]

    def chunk(j: int) -> None:
        a, b = bounds[j]
        step_ns, internal = np.zeros(b - a, dtype=np.int64), np.zeros(b - a)
        parts = (x[a:b] for x in (H, c, J, rdot, lb, ub, U, status, iterations))
        solve_sequence(states[j], *parts, step_ns, internal, False, 0)

    with ThreadPoolExecutor(max_workers=chunks) as pool:
        list(pool.map(chunk, range(chunks)))


def thread_count() -> int:
    """numba's thread count (the number of states :func:`solve_parallel` wants)."""
    return get_num_threads()


def solve_one(state, qp, U) -> tuple[int, int]:
    """One solve of a StepQP into U from Python (through :func:`solve_sequence`, so that a
    state class has one compiled stream entry and no second one for single solves)."""
    one = tuple(a[np.newaxis] for a in qp)
    U1 = U[np.newaxis]
    status = np.zeros(1, dtype=np.int64)
    iterations = np.zeros(1, dtype=np.int64)
    times = np.zeros(1, dtype=np.int64)
    solve_sequence(state, *one, U1, status, iterations, times, np.zeros(1), False, 0)
    return int(status[0]), int(iterations[0])
