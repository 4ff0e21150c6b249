"""Closed-loop tracking of a scenario: :func:`track` and the :class:`Trajectory` it returns.

A solver with a compiled kernel runs in :func:`rmpbench.compiled.loop.closed_loop` (tier
"compiled": no Python per step); any solver runs in :func:`rmpbench.pyloop.python_loop`
(tier "python-api": one ``solve_qp`` call per step). Both build the step's QP with the same
compiled scheme and integrate the same way, so their trajectories agree to the solvers'
accuracy.

A loop acts on the solver's own verdict; after it, outside the timed loop, every step the
solver labelled solved is checked as cross-validation checks an answer
(:func:`rmpbench.verify.verify_steps`: feasibility and scaled KKT residuals at the preset's
tolerances). A step that fails is relabelled FAILED or INACCURATE whatever the solver said,
and the trajectory is failed: no table takes a solver's "solved" on trust.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rmpbench.compiled.bundles import (
    loop_output,
    loop_work,
    robot_bundle,
    scheme_bundle,
    step_buffers,
)
from rmpbench.compiled.ffi import CLOCK_ADDRESS
from rmpbench.compiled.loop import closed_loop
from rmpbench.errors import ConfigError
from rmpbench.presets import load_preset
from rmpbench.pyloop import python_loop
from rmpbench.registry import get_solver
from rmpbench.scenario import Scenario, load_scenario
from rmpbench.scheme import build_step
from rmpbench.status import Status
from rmpbench.verify import relabel_note, verify_steps
from rmpbench.words import Clock, Tier

#: Timing tiers: how a time was measured (see rmpbench.words.Tier).
COMPILED = Tier.COMPILED
SOLVER_INTERNAL = Tier.SOLVER_INTERNAL
PYTHON_API = Tier.PYTHON_API


@dataclass
class Trajectory:
    """One closed-loop run.

    Attributes:
        scenario, solver, preset: what was run; tier: "compiled" or "python-api".
        t: times t_k [s] (N+1,).
        theta: joint angles θ_k [rad] (N+1, n).
        theta_dot: joint velocities θ̇_k [rad/s] (N, n): the answers the loop acted on, 0
            on steps the solver did not solve (a step the check relabelled keeps its answer).
        r_desired: r_d(t_k) [m] (N+1, m); r_actual: f(θ_k) [m] (N+1, m).
        status: per-step Status value (N,), after the check of every answer labelled solved.
        iterations: per-step iterations (N,), −1 where the solver does not report them.
        step_time: per-step solve time [s] (N,) in the run's tier, NaN where not recorded.
        internal_time: per-step solve time [s] by the solver's own clock (N,), NaN where it
            has none (the solver-internal tier; python-api runs only).
        total_time: wall time of the whole loop [s].
        failed: True when any step was not solved.
        message: the first failure's message, if any.
        extras: "residuals" (N, 5): the check of each answer labelled solved (columns
            rmpbench.verify.RESIDUALS; NaN on the other steps); "clock" (python-api runs):
            whose clock internal_time is (:func:`loop_clock`).
    """

    scenario: str
    solver: str
    preset: str
    tier: str
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    r_desired: np.ndarray
    r_actual: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    step_time: np.ndarray
    internal_time: np.ndarray
    total_time: float
    q_min: np.ndarray
    q_max: np.ndarray
    qd_min: np.ndarray
    qd_max: np.ndarray
    failed: bool = False
    message: str = ""
    inaccurate_steps: int = 0
    extras: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of control steps N."""
        return int(self.status.shape[0])

    @property
    def n_failed_steps(self) -> int:
        """Steps whose status was not SOLVED (``inaccurate_steps`` of them were applied:
        the solver said solved, the check found the answer inaccurate)."""
        return int(np.count_nonzero(self.status != Status.SOLVED))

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
        )
        qd_viol = max(
            float(np.max(self.qd_min - self.theta_dot, initial=0.0)),
            float(np.max(self.theta_dot - self.qd_max, initial=0.0)),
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
            "inaccurate_steps": self.inaccurate_steps,
            "iterations_mean": float(np.mean(known)) if known.size else float("nan"),
            "iterations_max": int(np.max(known)) if known.size else -1,
            "total_time": self.total_time,
        }
        for i, d in enumerate(drift):
            out[f"drift_{i + 1}"] = float(d)
        return out


def reference_arrays(scenario: Scenario, max_steps: int | None = None):
    """(t, r_d, ṙ_d) at the control steps of ``scenario`` on its task axes [s, m, m/s]."""
    N = scenario.steps if max_steps is None else min(scenario.steps, max_steps)
    t = np.arange(N + 1) * scenario.tau
    r, rdot = scenario.path.evaluate(t)
    axes = scenario.robot.axes
    return t, np.ascontiguousarray(r[:, axes]), np.ascontiguousarray(rdot[:, axes])


def as_scenario(scenario: Scenario | str) -> Scenario:
    """A Scenario, or the packaged scenario (or .toml file) of that name."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return load_scenario(scenario)
    raise TypeError(
        f"scenario: expected a Scenario or a scenario name, got {type(scenario).__name__}"
    )


def track(
    scenario: Scenario | str,
    solver,
    *,
    preset: str = "paper",
    tier: str | None = None,
    record_times: bool = False,
    time_limit: float | None = None,
    max_steps: int | None = None,
    warm: bool = True,
    budget: float | None = None,
    **settings: Any,
) -> Trajectory:
    """Track ``scenario`` in closed loop with the registered ``solver``.

    Args:
        scenario: a Scenario or the name of one.
        solver: a registry name, or a solver object with a compiled kernel (an analysis's
            method outside the registry; compiled tier only).
        preset: accuracy preset; ``settings`` override its values for this solver.
        tier: "compiled" (solvers with a kernel; the default for them) or "python-api"
            (every solver; the default for the others).
        record_times: time every step in the compiled tier (python-api steps always are).
        time_limit: [s] stop a python-api loop that runs longer; its remaining steps are
            NOT_RUN and the trajectory's message says so.
        max_steps: run only the first steps of the scenario.
        warm: each step starts from the previous answer (else every solve is cold).
        budget: [s] stop the loop once it has run this long, wherever it is on the path
            (compiled: checked every :data:`rmpbench.compiled.loop.BUDGET_EVERY` steps;
            python-api: every step); the trajectory then holds the steps run, as with
            ``max_steps``: none is NOT_RUN (unlike ``time_limit``). None, inf: no budget.

    Raises:
        ValueError: unknown solver, preset, tier or setting, or an invalid setting value.
        TypeError: ``scenario`` is neither a Scenario nor a name.
    """
    scenario = as_scenario(scenario)
    entry = get_solver(solver) if isinstance(solver, str) else solver
    tier = _tier(entry, tier)
    spec = load_preset(preset)
    merged = {**spec.settings_for(entry.name, entry.family), **settings}
    t, r_d, rdot_d = reference_arrays(scenario, max_steps)
    N = t.shape[0] - 1
    out, internal = loop_output(N, scenario.robot.n, scenario.robot.m), np.full(N, np.nan)
    loop = {"warm": warm, "record_times": record_times, "budget_ns": budget_ns(budget)}
    loop.update(preset=preset, settings=settings, time_limit=time_limit, clocks=set())
    total, message, dual, ran = _run_loop(
        entry, tier, scenario, merged, r_d, rdot_d, out, internal, **loop
    )
    if ran < N:  # stopped at its budget: the steps run, as with max_steps = ran
        t, r_d, rdot_d, internal, out = _first_steps(ran, t, r_d, rdot_d, internal, out)
        dual = None if dual is None else dual[:ran]
    labelled = out.status == Status.SOLVED  # what the loop applied as solved
    residuals, message = _checked(scenario, spec, t, r_d, rdot_d, out, dual, message)
    run = {"scenario": scenario.name, "solver": entry.name, "preset": preset, "tier": tier}
    traj = _trajectory(run, scenario.robot, t, r_d, out, internal, total, message)
    traj.inaccurate_steps = int(np.count_nonzero(labelled & (out.status == Status.INACCURATE)))
    traj.extras["residuals"] = residuals
    traj.extras["clock"] = loop_clock(loop["clocks"])  # whose clock internal_time is
    return traj


def loop_clock(clocks: set[str]) -> str | None:
    """The clock of a loop's internal times (:class:`rmpbench.words.Clock`) from its steps'
    clocks: "solver" only when every timed step was the solver's own; None with none."""
    if not clocks:
        return None
    return str(Clock.SOLVER) if clocks == {Clock.SOLVER} else str(Clock.WRAPPER)


def _run_loop(entry, tier, scenario, merged, r_d, rdot_d, out, internal, **loop: Any):
    """The loop of ``entry`` in ``tier`` into the records ``out`` and ``internal``;
    ``loop``: warm, record_times, budget_ns [ns] or 0, and preset, settings, time_limit of
    the python-api loop; (its wall time [s], its message, the duals (python-api; else
    None: the compiled loop keeps no dual, the check fits it), the steps run)."""
    N, m = r_d.shape[0] - 1, scenario.task.equality_rows(r_d.shape[1])
    budget = loop.pop("budget_ns")
    if tier == COMPILED:
        timing = (loop["record_times"], budget)
        args = (entry, scenario, merged, r_d, rdot_d, out, loop["warm"], timing)
        total, message, ran = _run_compiled(*args)
        return total, message, None, ran
    if not loop["warm"]:
        raise ConfigError("warm: a python-api loop is always warm-started")
    keep = ("preset", "settings", "time_limit", "clocks")
    dual = np.full((N, m), np.nan)
    total, message, ran = _run_python_api(
        entry.name, scenario, r_d, rdot_d, out, internal, dual, budget, **{k: loop[k] for k in keep}
    )
    return total, message, dual, ran


def _first_steps(ran: int, t, r_d, rdot_d, internal, out):
    """The records of a loop of N steps cut to its first ``ran`` steps."""
    N = internal.shape[0]
    cut = type(out)(*(a[: a.shape[0] - N + ran] for a in out))
    return t[: ran + 1], r_d[: ran + 1], rdot_d[: ran + 1], internal[:ran], cut


def _checked(scenario: Scenario, spec, t, r_d, rdot_d, out, dual, message: str):
    """Check every step of the loop's records ``out`` that the solver labelled solved
    (:func:`rmpbench.verify.verify_steps`, relabelling in ``out.status``); (the residuals,
    the loop's message or the first relabelled step's)."""
    solved = out.status == Status.SOLVED
    residuals = verify_steps(
        robot_bundle(scenario.robot),
        scheme_bundle(scenario),
        out.theta,
        r_d,
        rdot_d,
        out.theta_dot,
        out.status,
        spec.feasibility_tol,
        spec.kkt_tol,
        dual,
    )
    return residuals, _with_check(message, t, out.status, solved, residuals, spec)


def _with_check(message: str, t, status, solved, residuals, spec) -> str:
    """The loop's ``message``, or the first step the check relabelled (``solved``: what the
    solver labelled solved) when that comes before the loop's first failed step; a time
    limit's message is kept as it is."""
    relabelled = np.flatnonzero(solved & (status != Status.SOLVED))
    if not relabelled.size or "time limit" in message:
        return message
    k = int(relabelled[0])
    unsolved = np.flatnonzero(~solved & (status != Status.NOT_RUN))
    if message and unsolved.size and unsolved[0] < k:
        return message
    note = relabel_note(int(status[k]), residuals[k], spec.feasibility_tol, spec.kkt_tol)
    return f"step {k} (t = {t[k]:.4f} s): {Status(status[k]).label}: {note}"


def _tier(entry, tier: str | None) -> str:
    """The tier of a run of ``entry``: ``tier``, by default "compiled" for a solver with a
    kernel and "python-api" for the others; ValueError for another tier, or "compiled" for
    a solver without a kernel."""
    compiled = getattr(entry, "has_kernel", False)
    tier = tier or (COMPILED if compiled else PYTHON_API)
    if tier not in (COMPILED, PYTHON_API):
        raise ConfigError(f"tier: must be {COMPILED!r} or {PYTHON_API!r}, got {tier!r}")
    if tier == COMPILED and not compiled:
        raise ConfigError(f"tier: {entry.name} has no compiled kernel; use tier {PYTHON_API!r}")
    return tier


def budget_ns(budget: float | None) -> int:
    """``budget`` [s] of a loop or pass in ns; 0 (none) for None or inf. The budget starts
    when the loop does: in compiled code at its entry (after any compile or cache load), in
    a Python loop after its first solve (which may compile)."""
    if budget is None or not np.isfinite(budget):
        return 0
    if budget < 0:
        raise ConfigError(f"budget: must be a duration >= 0 s, got {budget!r}")
    return max(1, round(budget * 1e9))


def _run_compiled(
    entry, scenario: Scenario, settings: dict, r_d, rdot_d, out, warm: bool, timing: tuple
) -> tuple[float, str, int]:
    """The compiled-tier loop (no Python per step) into the records ``out``, with the state
    ``entry.state(n, m, settings, warm=warm)``; ``timing``: (record_times: each step timed
    by the compiled clock, budget [ns] or 0); (the loop's wall time [s], its message: the
    first failed step's reason where the solver keeps one (:func:`compiled_failure`), the
    steps run)."""
    record_times, budget = timing
    rb = scenario.robot
    robot, scheme = robot_bundle(rb), scheme_bundle(scenario)
    m_eq = scenario.task.equality_rows(rb.m)  # m, or 0 in the cost form
    H = first_hessian(robot, scheme, r_d, rdot_d)  # None: H = I; else H changes per step
    state = entry.state(rb.n, m_eq, settings, H=H, warm=warm)
    clock = CLOCK_ADDRESS if record_times else 0
    work = loop_work(rb.n, rb.m, m_eq)
    start = time.perf_counter()
    ran = closed_loop(robot, scheme, state, r_d, rdot_d, out, work, clock, CLOCK_ADDRESS, budget)
    total = time.perf_counter() - start
    tau = scenario.tau
    where = lambda k: f"step {k} (t = {k * tau:.4f} s)"  # noqa: E731 (as in _trajectory)
    return total, compiled_failure(entry, state, out.status[:ran], where), ran


def compiled_failure(entry, state, status: np.ndarray, where) -> str:
    """``WHERE: LABEL: reason`` of the first unsolved solve of a compiled pass, in the solver's
    words, when its state kept them (``entry.failure_note(state)``: the C ABI's state keeps
    the first failure's codes, which the compiled loop's per-step status codes cannot
    carry); "" otherwise. ``where(k)`` names step or QP k."""
    note = getattr(entry, "failure_note", None)
    kept = note(state) if note is not None else None
    unsolved = np.flatnonzero(status != Status.SOLVED)
    if kept is None or not unsolved.size or kept[0] != unsolved[0]:
        return ""
    return f"{where(int(kept[0]))}: {kept[1]}"


def _run_python_api(
    solver: str,
    scenario: Scenario,
    r_d,
    rdot_d,
    out,
    internal,
    dual,
    budget: int,
    **loop_settings,
) -> tuple[float, str, int]:
    """The python-api loop (one ``solve_qp`` call per step) of ``solver`` into the records
    ``out``, ``internal`` and ``dual`` (see :func:`rmpbench.pyloop.python_loop`;
    ``budget`` [ns] or 0; ``loop_settings``: preset, settings, time_limit); (the loop's
    wall time [s], its message, the steps run)."""
    robot, scheme = robot_bundle(scenario.robot), scheme_bundle(scenario)
    start = time.perf_counter()
    message, ran = python_loop(
        robot, scheme, solver, r_d, rdot_d, out, internal, dual, budget_ns=budget, **loop_settings
    )
    return time.perf_counter() - start, message, ran


def _trajectory(run: dict, rb, t, r_d, out, internal, total: float, message: str) -> Trajectory:
    """The Trajectory of a loop's records ``out`` and ``internal`` on the robot ``rb``;
    ``run``: the names of scenario, solver, preset and tier; ``total``: the loop's wall time
    [s]; ``message``: the loop's own (else the first failed step's, if any)."""
    status = out.status
    failed = bool(np.any(status != Status.SOLVED))
    if failed and not message:
        k = int(np.flatnonzero(status != Status.SOLVED)[0])
        message = f"step {k} (t = {t[k]:.4f} s): {Status(status[k]).label}"
    return Trajectory(
        **run,
        t=t,
        theta=out.theta,
        theta_dot=out.theta_dot,
        r_desired=r_d,
        r_actual=out.r_actual,
        status=status,
        iterations=out.iterations,
        step_time=np.where(out.step_ns >= 0, out.step_ns * 1e-9, np.nan),
        internal_time=internal,
        total_time=total,
        q_min=rb.q_min,
        q_max=rb.q_max,
        qd_min=rb.qd_min,
        qd_max=rb.qd_max,
        failed=failed,
        message=message,
    )


def first_hessian(robot, scheme, r_d: np.ndarray, rdot_d: np.ndarray) -> np.ndarray | None:
    """The H a solver state is made with for a loop or stream (``H`` of
    :meth:`rmpbench.compiled.solver.CompiledSolver.state`): None in the equality form
    (H = I), the H of step 0 at θ(0) in the cost form (whose H changes every step).

    Args:
        robot, scheme: a RobotBundle and a SchemeBundle.
        r_d, rdot_d: r_d(t_k) [m] and ṙ_d(t_k) [m/s] (N+1, m); row 0 is used.
    """
    if not scheme.cost:
        return None
    n, m = robot.q0.shape[0], r_d.shape[1]
    qp, jac = step_buffers(n, m, 0)
    pos, work = np.zeros(m), np.zeros((n + 4, 6))
    build_step(robot, scheme, robot.q0, r_d[0], rdot_d[0], qp, pos, work, jac)
    return qp.H.copy()
