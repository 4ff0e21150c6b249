"""Closed-loop tracking of a scenario, and the stream of QPs along its reference trajectory."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numba
import numpy as np
from numba import literally, njit

from rmpbench.plpe.core import ST_SOLVED, solve_into
from rmpbench.plpe.methods import E47, LVI94, M3, M4, M5, M6, METHOD_CODES
from rmpbench.presets import load_preset
from rmpbench.problem import QP, SOLVED, STATUSES, Solution
from rmpbench.reference import ReferenceFailure, reference_qp
from rmpbench.registry import get_solver, solve_qp
from rmpbench.scenario import Scenario
from rmpbench.scheme import build_step


@dataclass
class Trajectory:
    """One closed-loop run.

    Attributes:
        scenario, solver, preset: what was run.
        t: times t_k [s] (N+1,).
        theta: joint angles θ_k [rad] (N+1, n).
        theta_dot: joint velocities θ̇_k [rad/s] (N, n), 0 on steps that were not solved.
        r_desired: r_d(t_k) [m] (N+1, m); r_actual: f(θ_k) [m] (N+1, m).
        status: per-step status code, an index into STATUSES (N,).
        iterations: per-step iterations (N,), −1 where the solver does not report them.
        step_time: per-step solve time [s] (N,), NaN where not recorded.
        total_time: wall time of the whole loop [s].
        failed: True when any step was not solved.
        message: the first failure's message, if any.
    """

    scenario: str
    solver: str
    preset: str
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    r_desired: np.ndarray
    r_actual: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    step_time: np.ndarray
    total_time: float
    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    failed: bool = False
    message: str = ""
    extras: dict = field(default_factory=dict)

    @property
    def n_failed_steps(self) -> int:
        """Steps whose status was not "solved"."""
        return int(np.count_nonzero(self.status != ST_SOLVED))

    def error(self) -> np.ndarray:
        """End-effector error ε(t_k) = r_d(t_k) − f(θ_k) [m] (N+1, m) (Figs. 4, 6)."""
        return self.r_desired - self.r_actual

    def metrics(self) -> dict[str, Any]:
        """Drift (Tables III-IV), max position error (Figs. 4, 6), limit violations, effort."""
        drift = self.theta[-1] - self.theta[0]
        err = np.linalg.norm(self.error(), axis=1)
        q_viol = max(
            float(np.max(self.q_min - self.theta, initial=0.0)),
            float(np.max(self.theta - self.q_max, initial=0.0)),
            0.0,
        )
        qd_viol = max(
            float(np.max(self.qd_min - self.theta_dot, initial=0.0)),
            float(np.max(self.theta_dot - self.qd_max, initial=0.0)),
            0.0,
        )
        known = self.iterations[self.iterations >= 0]
        out: dict[str, Any] = {
            "drift": drift,
            "drift_norm": float(np.linalg.norm(drift)),
            "max_position_error": float(np.max(err)),
            "final_position_error": float(err[-1]),
            "joint_limit_violation": q_viol,
            "velocity_limit_violation": qd_viol,
            "failed_steps": self.n_failed_steps,
            "iterations_mean": float(np.mean(known)) if known.size else float("nan"),
            "iterations_max": int(np.max(known)) if known.size else -1,
            "total_time": self.total_time,
        }
        for i, d in enumerate(drift):
            out[f"drift_{i + 1}"] = float(d)
        return out


def _reference_arrays(scenario: Scenario, max_steps: int | None = None):
    robot = scenario.robot
    N = scenario.steps if max_steps is None else min(scenario.steps, max_steps)
    t = np.arange(N + 1) * scenario.tau
    r, rdot = scenario.path.evaluate(t)
    axes = robot.axes
    return t, np.ascontiguousarray(r[:, axes]), np.ascontiguousarray(rdot[:, axes])


@njit(cache=True)
def _now() -> float:
    with numba.objmode(t="float64"):
        t = time.perf_counter()
    return t


@njit(cache=True)
def track_compiled(method, args):
    """The whole closed loop for a PLPE method in compiled code (scheme, solve, integrate).

    Each step warm-starts from the previous step's U. A step that is not solved holds still
    (θ̇ = 0) and the next step starts again from the last solved U. With ``record_times``
    each step's solve is timed (through a short object-mode call, ~1 µs of overhead).
    ``args`` is the tuple (dh, modified, base, axes, q_min, q_max, …) built by :func:`track`.
    """
    (
        dh,
        modified,
        base,
        axes,
        q_min,
        q_max,
        qd_min,
        qd_max,
        theta0,
        r_d,
        rdot_d,
        lam,
        nu,
        kappa,
        tau,
        tol,
        max_iter,
        omega,
        rcond,
        record_times,
        theta,
        theta_dot,
        r_act,
        status,
        iterations,
        step_time,
    ) = args
    n = theta0.shape[0]
    m = axes.shape[0]
    N = r_d.shape[0] - 1
    H = np.eye(n)
    J = np.zeros((m, n))
    c = np.zeros(n)
    rdot = np.zeros(m)
    lb = np.zeros(n)
    ub = np.zeros(n)
    pos = np.zeros(m)
    work = np.zeros((n + 4, 6))
    F = np.zeros((6, n + m, n + m))
    V = (np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m), np.zeros(n + m))
    U = np.zeros(n + m)
    U_good = np.zeros(n + m)
    trace = np.zeros(0)
    th = np.zeros(n)  # θ_k, r_d(t_k), ṙ_d(t_k) copied in: cheaper than row views
    rk = np.zeros(m)
    rdk = np.zeros(m)
    for i in range(n):
        theta[0, i] = theta0[i]
    for k in range(N):
        for i in range(n):
            th[i] = theta[k, i]
        for r in range(m):
            rk[r] = r_d[k, r]
            rdk[r] = rdot_d[k, r]
        build_step(
            dh,
            modified,
            base,
            axes,
            q_min,
            q_max,
            qd_min,
            qd_max,
            th,
            theta0,
            rk,
            rdk,
            lam,
            nu,
            kappa,
            pos,
            J,
            c,
            rdot,
            lb,
            ub,
            work,
        )
        for r in range(m):
            r_act[k, r] = pos[r]
        t0 = _now() if record_times else 0.0
        st, it, _ = solve_into(
            literally(method),
            H,
            J,
            c,
            rdot,
            lb,
            ub,
            U,
            tol,
            max_iter,
            omega,
            rcond,
            F,
            V,
            trace,
            True,
        )
        if record_times:
            step_time[k] = _now() - t0
        status[k] = st
        iterations[k] = it
        if st == ST_SOLVED:
            for i in range(n + m):
                U_good[i] = U[i]
            for i in range(n):
                theta_dot[k, i] = U[i]
        else:
            for i in range(n + m):
                U[i] = U_good[i]
            for i in range(n):
                theta_dot[k, i] = 0.0
        for i in range(n):
            theta[k + 1, i] = th[i] + tau * theta_dot[k, i]
    build_step(
        dh,
        modified,
        base,
        axes,
        q_min,
        q_max,
        qd_min,
        qd_max,
        theta[N],
        theta0,
        r_d[N],
        rdot_d[N],
        lam,
        nu,
        kappa,
        pos,
        J,
        c,
        rdot,
        lb,
        ub,
        work,
    )
    for r in range(m):
        r_act[N, r] = pos[r]


# One entry per method, so that a call from Python passes the method to track_compiled as a
# compile-time constant (numba.literally) without numba's per-call literal re-dispatch.
@njit(cache=True)
def _track_94lvi(args):
    track_compiled(LVI94, args)


@njit(cache=True)
def _track_e47(args):
    track_compiled(E47, args)


@njit(cache=True)
def _track_m3(args):
    track_compiled(M3, args)


@njit(cache=True)
def _track_m4(args):
    track_compiled(M4, args)


@njit(cache=True)
def _track_m5(args):
    track_compiled(M5, args)


@njit(cache=True)
def _track_m6(args):
    track_compiled(M6, args)


TRACK_ENTRIES = (_track_94lvi, _track_e47, _track_m3, _track_m4, _track_m5, _track_m6)


def _empty(scenario: Scenario, N: int):
    n, m = scenario.robot.n, scenario.robot.m
    return (
        np.zeros((N + 1, n)),
        np.zeros((N, n)),
        np.zeros((N + 1, m)),
        np.zeros(N, dtype=np.int64),
        np.full(N, -1, dtype=np.int64),
        np.full(N, np.nan),
    )


def _robot_args(scenario: Scenario):
    rb = scenario.robot
    return (rb.dh, rb.modified, rb.base, rb.axes, rb.q_min, rb.q_max, rb.qd_min, rb.qd_max)


def _finish(scenario, solver, preset, t, r_d, arrays, total, message="") -> Trajectory:
    theta, theta_dot, r_act, status, iterations, step_time = arrays
    rb = scenario.robot
    failed = bool(np.any(status != ST_SOLVED))
    if failed and not message:
        k = int(np.flatnonzero(status != ST_SOLVED)[0])
        message = f"step {k} (t = {t[k]:.4f} s): {STATUSES[status[k]]}"
    return Trajectory(
        scenario=scenario.name,
        solver=solver,
        preset=preset,
        t=t,
        theta=theta,
        theta_dot=theta_dot,
        r_desired=r_d,
        r_actual=r_act,
        status=status,
        iterations=iterations,
        step_time=step_time,
        total_time=total,
        q_min=rb.q_min,
        q_max=rb.q_max,
        qd_min=rb.qd_min,
        qd_max=rb.qd_max,
        failed=failed,
        message=message,
    )


def track(
    scenario: Scenario,
    solver: str,
    *,
    preset: str = "paper",
    record_times: bool = False,
    time_limit: float | None = None,
    max_steps: int | None = None,
    **settings: Any,
) -> Trajectory:
    """Track ``scenario`` in closed loop with the registered ``solver``.

    PLPE methods run the whole loop in compiled code; other solvers are called once per step
    from Python with the previous step's Solution as warm start. ``record_times`` stores each
    step's solve time (always stored for non-PLPE solvers). ``settings`` override the preset.
    ``time_limit`` [s] stops a Python-driven loop that runs longer; its remaining steps are
    marked "failed" and the trajectory's message says so. ``max_steps`` runs only the first
    steps of the scenario (for benchmarks of slow solvers).
    """
    get_solver(solver)  # a ValueError for an unknown name
    t, r_d, rdot_d = _reference_arrays(scenario, max_steps)
    N = t.shape[0] - 1
    arrays = _empty(scenario, N)
    rb = scenario.robot
    if solver in METHOD_CODES:
        cfg = load_preset(preset).settings_for(solver)
        cfg.update(settings)
        start = time.perf_counter()
        TRACK_ENTRIES[METHOD_CODES[solver]](
            (
                *_robot_args(scenario),
                rb.q0,
                r_d,
                rdot_d,
                scenario.lam,
                scenario.nu,
                scenario.kappa,
                scenario.tau,
                float(cfg["tol"]),
                int(cfg["max_iter"]),
                float(cfg["omega"]),
                float(cfg["rcond"]),
                record_times,
                *arrays,
            )
        )
        total = time.perf_counter() - start
        return _finish(scenario, solver, preset, t, r_d, arrays, total)
    theta, theta_dot, r_act, status, iterations, step_time = arrays
    n, m = rb.n, rb.m
    H = np.eye(n)
    work = np.zeros((n + 4, 6))
    theta[0] = rb.q0
    previous: Solution | None = None
    message = ""
    start = time.perf_counter()
    for k in range(N):
        if time_limit is not None and time.perf_counter() - start > time_limit:
            status[k:] = STATUSES.index("failed")
            theta[k + 1 :] = theta[k]
            message = f"time limit of {time_limit:g} s reached at step {k} of {N}"
            break
        pos, J, rdot = np.zeros(m), np.zeros((m, n)), np.zeros(m)
        c, lb, ub = np.zeros(n), np.zeros(n), np.zeros(n)
        build_step(
            *_robot_args(scenario),
            theta[k],
            rb.q0,
            r_d[k],
            rdot_d[k],
            scenario.lam,
            scenario.nu,
            scenario.kappa,
            pos,
            J,
            c,
            rdot,
            lb,
            ub,
            work,
        )
        r_act[k] = pos
        qp = QP(H=H, c=c, J=J, rdot=rdot, lb=lb, ub=ub)
        t0 = time.perf_counter()
        sol = solve_qp(solver, qp, preset=preset, warm_start=previous, **settings)
        step_time[k] = time.perf_counter() - t0
        status[k] = STATUSES.index(sol.status)
        iterations[k] = -1 if sol.iterations is None else sol.iterations
        if sol.status == SOLVED and sol.x is not None:
            theta_dot[k] = sol.x
            previous = sol
        else:
            theta_dot[k] = 0.0
            message = message or f"step {k} (t = {t[k]:.4f} s): {sol.status}: {sol.message}"
        theta[k + 1] = theta[k] + scenario.tau * theta_dot[k]
    total = time.perf_counter() - start
    pos = np.zeros(m)
    build_step(
        *_robot_args(scenario),
        theta[-1],
        rb.q0,
        r_d[-1],
        rdot_d[-1],
        scenario.lam,
        scenario.nu,
        scenario.kappa,
        pos,
        np.zeros((m, n)),
        np.zeros(n),
        np.zeros(m),
        np.zeros(n),
        np.zeros(n),
        work,
    )
    r_act[-1] = pos
    return _finish(scenario, solver, preset, t, r_d, arrays, total, message)


@dataclass
class SubproblemStream:
    """The QPs along a scenario's reference trajectory, with their verified optima.

    The reference trajectory is the closed loop driven by the verified optimum x*_k of every
    step, so every solver is scored on identical inputs. Fields follow qpsolvers' Problem:
    P (N, n, n), q (N, n), A (N, m, n), b (N, m), lb, ub (N, n); x_ref (N, n) and
    dual_ref (N, m) are the optima, active (N, n) marks active bounds, theta (N+1, n) is
    the reference trajectory.
    """

    scenario: str
    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    x_ref: np.ndarray
    dual_ref: np.ndarray
    active: np.ndarray
    theta: np.ndarray

    def __len__(self) -> int:
        return self.q.shape[0]

    def qp(self, k: int) -> QP:
        """The k-th problem."""
        return QP(
            H=self.P[k], c=self.q[k], J=self.A[k], rdot=self.b[k], lb=self.lb[k], ub=self.ub[k]
        )

    @property
    def active_fraction(self) -> float:
        """Share of steps whose optimum has at least one active bound."""
        return float(np.mean(np.any(self.active, axis=1))) if len(self) else 0.0

    def save(self, path: str | FilePath) -> None:
        """Write an .npz file (fields as above)."""
        np.savez_compressed(
            path,
            scenario=np.array(self.scenario),
            P=self.P,
            q=self.q,
            A=self.A,
            b=self.b,
            lb=self.lb,
            ub=self.ub,
            x_ref=self.x_ref,
            dual_ref=self.dual_ref,
            active=self.active,
            theta=self.theta,
        )

    @classmethod
    def load(cls, path: str | FilePath) -> SubproblemStream:
        """Read a file written by :meth:`save`."""
        with np.load(path) as data:
            fields = {k: data[k] for k in data.files}
        fields["scenario"] = str(fields["scenario"])
        return cls(**fields)


def subproblems(scenario: Scenario, *, stride: int = 1) -> SubproblemStream:
    """The QP of every step along the reference trajectory (every ``stride``-th kept).

    Raises:
        ReferenceFailure: when the optimum of some step cannot be verified.
    """
    if stride < 1:
        raise ValueError(f"stride: must be ≥ 1, got {stride}")
    rb = scenario.robot
    t, r_d, rdot_d = _reference_arrays(scenario)
    n, m, N = rb.n, rb.m, scenario.steps
    H = np.eye(n)
    work = np.zeros((n + 4, 6))
    theta = np.zeros((N + 1, n))
    theta[0] = rb.q0
    keep = list(range(0, N, stride))
    K = len(keep)
    out = {
        "q": np.zeros((K, n)),
        "A": np.zeros((K, m, n)),
        "b": np.zeros((K, m)),
        "lb": np.zeros((K, n)),
        "ub": np.zeros((K, n)),
        "x_ref": np.zeros((K, n)),
        "dual_ref": np.zeros((K, m)),
        "active": np.zeros((K, n), dtype=bool),
    }
    j = 0
    for k in range(N):
        pos, J, c, rdot = np.zeros(m), np.zeros((m, n)), np.zeros(n), np.zeros(m)
        lb, ub = np.zeros(n), np.zeros(n)
        build_step(
            *_robot_args(scenario),
            theta[k],
            rb.q0,
            r_d[k],
            rdot_d[k],
            scenario.lam,
            scenario.nu,
            scenario.kappa,
            pos,
            J,
            c,
            rdot,
            lb,
            ub,
            work,
        )
        qp = QP(H=H, c=c, J=J, rdot=rdot, lb=lb, ub=ub)
        try:
            ref = reference_qp(qp)
        except ReferenceFailure as exc:
            raise ReferenceFailure(
                f"{scenario.name}: step {k} (t = {t[k]:.4f} s): {exc}", exc.kkt, exc.infeasible
            ) from None
        theta[k + 1] = theta[k] + scenario.tau * ref.x
        if j < K and keep[j] == k:
            for key, value in (
                ("q", c),
                ("A", J),
                ("b", rdot),
                ("lb", lb),
                ("ub", ub),
                ("x_ref", ref.x),
                ("dual_ref", ref.dual),
                ("active", ref.active_lower | ref.active_upper),
            ):
                out[key][j] = value
            j += 1
    P = np.broadcast_to(H, (K, n, n)).copy()
    return SubproblemStream(scenario=scenario.name, P=P, theta=theta, **out)


__all__ = [
    "SubproblemStream",
    "Trajectory",
    "subproblems",
    "track",
    "track_compiled",
]
