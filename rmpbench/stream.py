"""The stream of QPs along a scenario's reference trajectory, and one pass of a solver over it.

- :func:`subproblems`: the QP of every step along the reference trajectory (the closed loop
  driven by each step's verified optimum), with those optima;
- :func:`solve_along`: a solver over a stream, warm-started in sequence or cold, every
  answer compared with the verified optimum under one success rule.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rmpbench.checks import checked_status
from rmpbench.compiled.bundles import robot_bundle, scheme_bundle, step_buffers
from rmpbench.compiled.ffi import CLOCK_ADDRESS
from rmpbench.compiled.loop import solve_sequence
from rmpbench.errors import ConfigError
from rmpbench.presets import load_preset
from rmpbench.problem import QP, QP_FIELDS, Solution
from rmpbench.reference import ReferenceFailure, reference_qp
from rmpbench.registry import get_solver, solve_qp
from rmpbench.scenario import Scenario
from rmpbench.scheme import build_step
from rmpbench.status import Status
from rmpbench.tracking import as_scenario, budget_ns, reference_arrays
from rmpbench.words import Tier

#: K QPs stacked: each of :data:`rmpbench.problem.QP_FIELDS` with the K problems first,
#: H (K, n, n), c (K, n), J (K, m, n), rdot (K, m), lb, ub (K, n).
QPStack = NamedTuple("QPStack", [(name, np.ndarray) for name in QP_FIELDS])


@dataclass
class SubproblemStream:
    """The QPs along a scenario's reference trajectory, with their verified optima.

    Attributes:
        scenario: the scenario's name.
        qps: the QPs of the K kept steps, stacked (:data:`QPStack`).
        x_ref (K, n), dual_ref (K, m): the verified optima; active (K, n): their active
            bounds; step (K,): each QP's control-step index; theta (N+1, n): the reference
            trajectory.
    """

    scenario: str
    qps: QPStack
    x_ref: np.ndarray
    dual_ref: np.ndarray
    active: np.ndarray
    step: np.ndarray
    theta: np.ndarray

    def __len__(self) -> int:
        return self.qps.c.shape[0]

    def qp(self, k: int) -> QP:
        """The k-th problem."""
        return QP(*(a[k] for a in self.qps))

    def arrays(self, sel=slice(None)) -> tuple[np.ndarray, ...]:
        """(H, c, J, rdot, lb, ub) of the selected problems, C-contiguous."""
        return tuple(np.ascontiguousarray(a[sel]) for a in self.qps)

    @property
    def active_fraction(self) -> float:
        """Share of steps whose optimum has at least one active bound."""
        return float(np.mean(np.any(self.active, axis=1))) if len(self) else 0.0

    def fields(self) -> dict[str, np.ndarray]:
        """Every array by name, the QP's under :data:`QP_FIELDS`, then x_ref … theta: the
        entries of the stream's file (:meth:`save`) and of a stream case's record."""
        out = self.qps._asdict()
        out.update((k, v) for k, v in vars(self).items() if k not in ("scenario", "qps"))
        return out

    @classmethod
    def from_fields(cls, scenario: str, fields: Mapping[str, np.ndarray]) -> SubproblemStream:
        """The stream of ``scenario`` whose arrays are ``fields`` (as :meth:`fields` gives
        them; a "scenario" entry is ignored)."""
        rest = {k: v for k, v in fields.items() if k not in QP_FIELDS and k != "scenario"}
        return cls(scenario=str(scenario), qps=QPStack(*(fields[f] for f in QP_FIELDS)), **rest)

    def save(self, path: str | Path) -> None:
        """Write an .npz file: the scenario's name and :meth:`fields`."""
        with open(path, "wb") as fh:
            np.savez_compressed(fh, scenario=np.array(self.scenario), **self.fields())

    @classmethod
    def load(cls, path: str | Path) -> SubproblemStream:
        """Read a file written by :meth:`save`."""
        with np.load(path) as data:
            fields = {k: data[k] for k in data.files}
        return cls.from_fields(str(fields["scenario"]), fields)


def subproblems(
    scenario: Scenario | str, *, stride: int = 1, max_steps: int | None = None
) -> SubproblemStream:
    """The QP of every step along the reference trajectory (every ``stride``-th kept), of
    the first ``max_steps`` steps only when that is given.

    Raises:
        ValueError: stride < 1.
        ReferenceFailure: when the optimum of some step cannot be verified.
    """
    if not isinstance(stride, int) or stride < 1:
        raise ConfigError(f"stride: must be an integer ≥ 1, got {stride!r}")
    scenario = as_scenario(scenario)
    rb = scenario.robot
    t, r_d, rdot_d = reference_arrays(scenario, max_steps)
    n, m, N = rb.n, rb.m, t.shape[0] - 1
    m_eq = scenario.task.equality_rows(m)  # the QP's equality rows: m, or 0 (cost form)
    robot, scheme = robot_bundle(rb), scheme_bundle(scenario)
    (qp, jac), pos, work = step_buffers(n, m, m_eq), np.zeros(m), np.zeros((n + 4, 6))
    theta = np.zeros((N + 1, n))
    theta[0] = rb.q0
    keep = np.arange(0, N, stride)
    out: dict[str, Any] = {f: np.zeros((keep.size, *getattr(qp, f).shape)) for f in QP_FIELDS}
    out["x_ref"], out["dual_ref"] = np.zeros((keep.size, n)), np.zeros((keep.size, m_eq))
    out["active"] = np.zeros((keep.size, n), dtype=bool)
    j = 0
    for k in range(N):
        build_step(robot, scheme, theta[k], r_d[k], rdot_d[k], qp, pos, work, jac)
        try:
            ref = reference_qp(QP(*qp))
        except ReferenceFailure as exc:
            raise ReferenceFailure(
                f"{scenario.name}: step {k} (t = {t[k]:.4f} s): {exc}", exc.kkt, exc.infeasible
            ) from None
        theta[k + 1] = theta[k] + scenario.tau * ref.x
        if j < keep.size and keep[j] == k:
            for f in QP_FIELDS:
                out[f][j] = getattr(qp, f)
            out["x_ref"][j], out["dual_ref"][j] = ref.x, ref.dual
            out["active"][j] = ref.active_lower | ref.active_upper
            j += 1
    return SubproblemStream.from_fields(scenario.name, {**out, "step": keep, "theta": theta})


@dataclass
class AlongResult:
    """A solver's pass over a stream: per-QP arrays (K,) and the one success rule.

    Attributes:
        solver, preset, tier, warm: what was run.
        status: Status value per QP; iterations: −1 where unknown.
        x: answers (K, n), NaN where there is none.
        time_s: solve time per QP [s] in ``tier`` (compiled: the kernel alone; python-api:
            the solver's call through its Python API, rmpbench's checks not included);
            internal_s: the solver's own solve time [s] (NaN where it has none).
        kkt: the worst scaled KKT residual of each answer labelled solved by the solver
            (rmpbench.checks.kkt_residuals; NaN where there is none).
        x_error: ‖x − x*‖∞ [rad/s] of every answer with an x, whatever its status (an
            answer the checks relabelled inaccurate or failed keeps its measured
            distance); inf where there is no x. objective_gap: f(x) − f(x*); violation:
            worst of ‖Jx − rdot‖∞ and the bound violation; both inf where there is no x.
        passed: status SOLVED and x_error ≤ success_tol (the preset's): the status (what
            the checks decided) and the distance are separate columns.
        message: the first failure's message, if any.
    """

    solver: str
    preset: str
    tier: str
    warm: bool
    success_tol: float
    status: np.ndarray
    iterations: np.ndarray
    x: np.ndarray
    time_s: np.ndarray
    internal_s: np.ndarray
    kkt: np.ndarray
    x_error: np.ndarray
    objective_gap: np.ndarray
    violation: np.ndarray
    passed: np.ndarray
    message: str = ""

    def summary(self) -> dict[str, Any]:
        """Shares, errors and time statistics of the pass.

        success_rate: the share passed (an answer without x is a failure);
        answers_missing: how many QPs have no x (none returned, or NaN/inf entries);
        x_error_median, x_error_p99 (the 0.99 quantile, "higher"), x_error_worst,
        objective_gap_worst, violation_worst (worst |·|): over the answers that have an x,
        whatever their status (NaN when none has).
        """
        with_x = np.all(np.isfinite(self.x), axis=1)

        def over_x(a, stat):
            return float(stat(np.abs(a[with_x]))) if with_x.any() else float("nan")

        def p99(a):
            return np.quantile(a, 0.99, method="higher")

        return {
            "problems": int(self.status.shape[0]),
            "success_rate": float(np.mean(self.passed)),
            "solved_rate": float(np.mean(self.status == Status.SOLVED)),
            "answers_missing": int(np.count_nonzero(~with_x)),
            "x_error_median": over_x(self.x_error, np.median),
            "x_error_p99": over_x(self.x_error, p99),
            "x_error_worst": over_x(self.x_error, np.max),
            "objective_gap_worst": over_x(self.objective_gap, np.max),
            "violation_worst": over_x(self.violation, np.max),
            "time_median": float(np.nanmedian(self.time_s)),
            "internal_median": float(np.nanmedian(self.internal_s))
            if np.isfinite(self.internal_s).any()
            else float("nan"),
            "kkt_worst": float(np.nanmax(self.kkt)) if np.isfinite(self.kkt).any() else np.nan,
            "iterations_mean": float(np.mean(self.iterations[self.iterations >= 0]))
            if np.any(self.iterations >= 0)
            else float("nan"),
        }


def solve_along(
    stream: SubproblemStream,
    solver: str,
    preset: str = "paper",
    *,
    warm: bool = True,
    tier: str | None = None,
    sel=slice(None),
    budget: float | None = None,
    **settings: Any,
) -> AlongResult:
    """Solve the stream's QPs (``sel`` of them) with ``solver`` and score every answer.

    ``warm``: each QP starts from the previous answer when that one was solved (what a
    control loop does), else from scratch; without ``warm`` every QP starts cold.
    ``tier``: "compiled" runs the solver's kernel over the stream with no Python per QP
    (solvers with a kernel; their default), "python-api" calls solve_qp once per QP.
    ``budget`` [s]: the pass stops once it has run this long (compiled: checked every
    :data:`rmpbench.compiled.loop.BUDGET_EVERY` QPs), and the result holds the first QPs
    of ``sel`` it solved only; None or inf: no budget.
    """
    entry = get_solver(solver)
    compiled = getattr(entry, "has_kernel", False)
    tier = tier or (Tier.COMPILED if compiled else Tier.PYTHON_API)
    spec = load_preset(preset)
    arrays = stream.arrays(sel)
    budget = budget_ns(budget)
    if tier == Tier.COMPILED:
        if not compiled:
            raise ConfigError(f"tier: {solver} has no compiled kernel; use tier 'python-api'")
        raw = _along_compiled(entry, spec, arrays, warm, settings, budget)
    elif tier == Tier.PYTHON_API:
        raw = _along_python(solver, preset, stream, sel, warm, settings, budget)
    else:
        raise ConfigError(f"tier: must be 'compiled' or 'python-api', got {tier!r}")
    ran = raw["status"].shape[0]  # fewer than asked when the pass stopped at its budget
    arrays = tuple(a[:ran] for a in arrays)
    if tier == Tier.COMPILED:
        _check_compiled(raw, arrays, spec)
    return _scored(raw, arrays, stream.x_ref[sel][:ran], solver, preset, tier, warm, spec)


def _check_compiled(raw: dict, arrays, spec) -> None:
    """The checks solve_qp applies to each answer, applied to a compiled pass's answers.

    They relabel a status, never drop an x: the x of QPs without an answer (``raw["given"]``
    false) becomes NaN, every other x stays to be measured."""
    for k in np.flatnonzero(np.isin(raw["status"], (Status.SOLVED, Status.INFEASIBLE))):
        qp = QP(*(a[k] for a in arrays))
        x = raw["x"][k] if raw["status"][k] == Status.SOLVED else None
        status, note, residuals = checked_status(
            qp, x, Status(raw["status"][k]), spec, raw["dual"][k]
        )
        raw["status"][k] = status
        raw["kkt"][k] = residuals.get("kkt", np.nan)
        raw["message"] = raw["message"] or (f"QP {k}: {note}" if note else "")
    raw["x"][~raw.pop("given")] = np.nan


def _scored(raw, arrays, x_ref, solver, preset, tier, warm, spec) -> AlongResult:
    K = raw["status"].shape[0]
    x = raw["x"]
    x_error, gap, violation = np.full(K, np.inf), np.full(K, np.inf), np.full(K, np.inf)
    for k in np.flatnonzero(np.all(np.isfinite(x), axis=1)):  # every x, whatever its status
        qp = QP(*(a[k] for a in arrays))
        x_error[k] = float(np.max(np.abs(x[k] - x_ref[k])))
        gap[k] = qp.objective(x[k]) - qp.objective(x_ref[k])
        violation[k] = max(qp.equality_residual(x[k]), qp.bound_violation(x[k]))
    passed = (raw["status"] == Status.SOLVED) & (x_error <= spec.success_tol)
    return AlongResult(
        solver=solver,
        preset=preset,
        tier=tier,
        warm=warm,
        success_tol=spec.success_tol,
        status=raw["status"],
        iterations=raw["iterations"],
        x=x,
        time_s=raw["time_s"],
        internal_s=raw["internal_s"],
        kkt=raw["kkt"],
        x_error=x_error,
        objective_gap=gap,
        violation=violation,
        passed=passed,
        message=raw["message"],
    )


def private_arrays(entry, arrays: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """``arrays`` for a compiled pass of ``entry``: a copy of them (C-contiguous, one bulk
    copy each) when the solver ``needs_private_inputs`` (a C-ABI library or a numba
    plug-in reads the arrays themselves and may write into them against the contract's
    "read only": then only its own pass sees it), else ``arrays`` themselves (the package's
    own kernels never write their QP)."""
    if not getattr(entry, "needs_private_inputs", False):
        return arrays
    return tuple(np.array(a, dtype=np.float64, order="C") for a in arrays)


def _along_compiled(entry, spec, arrays, warm, settings, budget=0):
    """The compiled pass of ``entry`` over ``arrays`` (its private copy where it needs one,
    made before the pass: the checks and scores then read the stream's own arrays)."""
    K, n = arrays[1].shape
    m = arrays[3].shape[1]
    merged = dict(spec.settings_for(entry.name), **settings)
    H0 = arrays[0][0]
    # H = I in every QP: a state for H = I; else one made with the first QP's H, whose
    # kernel reads each QP's H (the cost form's H changes from QP to QP)
    identity = bool(np.all(arrays[0] == np.eye(n)))
    state = entry.state(n, m, merged, H=None if identity else H0, warm=warm)
    U = np.zeros((K, n + m))
    status = np.zeros(K, dtype=np.int64)
    iterations = np.zeros(K, dtype=np.int64)
    step_ns = np.full(K, -1, dtype=np.int64)
    internal = np.full(K, np.nan)
    records = (U, status, iterations, step_ns, internal)
    given = private_arrays(entry, arrays)
    K = solve_sequence(state, *given, *records, warm, CLOCK_ADDRESS, CLOCK_ADDRESS, budget)
    U, status, iterations, step_ns, internal = (a[:K] for a in records)
    from rmpbench.tracking import compiled_failure

    return {
        "status": status,
        "iterations": iterations,
        "x": U[:, :n].copy(),
        "dual": U[:, n:].copy(),
        "given": _given(U[:, :n], status, warm),
        "time_s": step_ns * 1e-9,
        "internal_s": internal,
        "kkt": np.full(K, np.nan),
        # the first unsolved QP's reason, in the solver's words where its state keeps them
        "message": compiled_failure(entry, state, status, lambda k: f"QP {k}"),
    }


#: The kernel statuses that come with an answer in U (the kernel contract: U is left as it
#: was when there is none); the checks may relabel a SOLVED one, never drop its x.
_WITH_ANSWER = (Status.SOLVED, Status.INACCURATE, Status.MAX_ITER)


def _given(x: np.ndarray, status: np.ndarray, warm: bool) -> np.ndarray:
    """Which QPs of a compiled pass have an x from the solver (bool (K,)): a finite x
    with a kernel status of :data:`_WITH_ANSWER`, and, unless SOLVED, an x other than the
    start point :func:`rmpbench.compiled.loop.solve_sequence` gave it (the previous answer
    when warm and that one was solved, else zero), which a kernel with no answer leaves."""
    start = np.zeros_like(x)
    if warm and x.shape[0] > 1:
        carried = status[:-1] == Status.SOLVED
        start[1:][carried] = x[:-1][carried]
    moved = np.any(x != start, axis=1)
    kept = np.isin(status, _WITH_ANSWER) & ((status == Status.SOLVED) | moved)
    return kept & np.all(np.isfinite(x), axis=1)


def _along_python(solver, preset, stream, sel, warm, settings, budget=0):
    idx = np.arange(len(stream))[sel]
    K, n = idx.size, stream.qps.c.shape[1]
    status = np.zeros(K, dtype=np.int64)
    iterations = np.full(K, -1, dtype=np.int64)
    x = np.full((K, n), np.nan)
    time_s = np.zeros(K)
    internal = np.full(K, np.nan)
    kkt = np.full(K, np.nan)
    previous: Solution | None = None
    message, deadline = "", 0
    for j, k in enumerate(idx):
        if j == 1 and budget:  # the budget starts after the first solve (it may compile)
            deadline = time.monotonic_ns() + budget
        if budget and j > 0 and time.monotonic_ns() >= deadline:
            status, iterations, x, time_s, internal, kkt = (
                a[:j] for a in (status, iterations, x, time_s, internal, kkt)
            )
            break
        qp = stream.qp(int(k))
        sol = solve_qp(solver, qp, preset=preset, warm_start=previous, **settings)
        time_s[j] = sol.wall_time
        status[j] = sol.status
        kkt[j] = sol.extras.get("kkt", {}).get("kkt", np.nan)
        iterations[j] = -1 if sol.iterations is None else sol.iterations
        if sol.solve_time is not None:
            internal[j] = sol.solve_time
        if sol.x is not None:  # whatever the status: solve_qp drops only a non-finite x
            x[j] = sol.x
        previous = sol if (warm and sol.solved) else None
        if not sol.solved:
            message = message or f"QP {k}: {sol.status.label}: {sol.message}"
    return {
        "status": status,
        "iterations": iterations,
        "x": x,
        "time_s": time_s,
        "internal_s": internal,
        "kkt": kkt,
        "message": message,
    }
