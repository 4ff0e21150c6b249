"""The cases of a run or a sweep, as the workers run them.

A case is one unit of work, at one grid point (:class:`rmpbench.grid.Point`; empty: the
run's own settings):

- ``stream``: a scenario's subproblem stream with its verified optima (untimed);
- ``track``: one closed loop of a scenario with a solver in one timing tier (compiled:
  no Python per step; python-api: one ``solve_qp`` call per step);
- ``xval``: a solver over the identical QPs of the stream, every answer scored against the
  verified optimum (timed or, for the time–accuracy front's extra points, untimed).

Each case function returns ``{"row": record, "files": {path in the run folder: arrays}}``
and never raises: an exception becomes a row of status "error". The client stores both.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rmpbench.errors import ConfigError, NotApplicable
from rmpbench.grid import Point
from rmpbench.metrics import (
    percentiles,
    profile_sgm_fail_time,
    profile_sgm_shift,
    shifted_geometric_mean,
)
from rmpbench.naming import KEY_SEPARATOR, key_part
from rmpbench.quick import quick
from rmpbench.registry import get_solver
from rmpbench.scenario import Scenario, ScenarioSource, with_changes
from rmpbench.status import Status
from rmpbench.stream import SubproblemStream, solve_along, subproblems
from rmpbench.tracking import Trajectory, track
from rmpbench.words import CaseStatus, Kind, Tier

#: Steps of the untimed passes that compile (or load) a solver's kernels before its timed
#: loop, and from which the loop's duration is projected.
WARM_STEPS = 20
#: QPs of the untimed pass that projects a stream pass's duration.
PROBE_QPS = 20
#: [s] A compiled loop whose warm-up step takes at least this long is timed per step in
#: its one pass (the clock's some 40 ns a step are then ≤ 0.4 % of it), so that a loop that
#: slows down and stops at its budget still has its latencies (M3 at tol 1e-7 on
#: five_star_joint5_limit: some 30 µs a step in its warm-up, 1.4-1.9 ms after 3000 steps).
TIMED_PASS_STEP = 10e-6


@dataclass(frozen=True)
class CaseSettings:
    """What every case of a run does, as data (sent to the workers, in the fingerprint).

    Attributes:
        preset: the run's accuracy preset (a point may name another).
        xval_stride: keep every xval_stride-th QP of each stream.
        case_time_limit: [s] a python-api loop still running then stops (NOT_RUN steps);
            the engine ends any case or JIT warm-up running longer (numba compiling not
            counted), and a solver's timed cases with its warm-up.
        loop_budget: [s] a closed loop projected (from its warm-up) to run longer runs its
            first steps only, as many as fit, at least ``min_steps``; and any loop stops
            when it has run this long, wherever it is on the path (a method that slows
            down after its warm-up): it is then sampled at the steps it ran.
        xval_budget: [s] likewise for a pass over a stream: every j-th QP, and the pass
            stops when it has run this long (sampled at the QPs it solved).
        min_steps: the fewest steps a sampled loop keeps.
        python_api_steps: python-api loops run their first steps only (0: all).
        sgm_shift, sgm_fail_time: [s] the shifted geometric mean of per-QP times, and the
            time charged to a QP not answered within success_tol (qpbenchmark's rule).
        quick: every scenario at the quick control step (rmpbench.quick).
    """

    preset: str = "high"
    xval_stride: int = 10
    case_time_limit: float = 120.0
    loop_budget: float = 2.0
    xval_budget: float = 5.0
    min_steps: int = 50
    python_api_steps: int = 2000
    sgm_shift: float = field(default_factory=profile_sgm_shift)
    sgm_fail_time: float = field(default_factory=profile_sgm_fail_time)
    quick: bool = False

    def scenario(self, source: ScenarioSource, point: Point | None = None) -> Scenario:
        """The scenario as the run uses it: the point's parameters, then the quick step."""
        sc = (point or Point()).scenario(source)
        if self.quick:
            sc = with_changes(sc, tau=quick().tau_for(sc))
        if sc.steps < 1:
            raise ConfigError(f"{source.where}: T = {sc.T} s at τ = {sc.tau} s gives no step")
        return sc

    def loop_steps(self, steps: int, per_step: float, tier: str) -> int:
        """How many of a loop's ``steps`` to run, given a projected ``per_step`` [s]."""
        cap = steps
        if tier == Tier.PYTHON_API and self.python_api_steps > 0:
            cap = min(cap, self.python_api_steps)
        if math.isfinite(per_step) and per_step * cap > self.loop_budget:
            cap = max(min(self.min_steps, steps), int(self.loop_budget / per_step))
        return min(cap, steps)

    def one_timed_pass(self, steps: int, per_step: float) -> bool:
        """Whether a compiled loop of ``steps`` at a projected ``per_step`` [s] times every
        step in its one pass rather than in a second pass after an untimed one: when its
        step takes at least :data:`TIMED_PASS_STEP`, or the two passes would not fit
        ``loop_budget``. Its total time then includes the clock's some 40 ns a step: at
        most 0.4 % of the step, or 40 ns · 2·steps / loop_budget (< 0.1 % for 15 000 steps
        and 2 s)."""
        if not math.isfinite(per_step) or per_step >= TIMED_PASS_STEP:
            return True
        return 2 * per_step * steps > self.loop_budget

    def xval_every(self, problems: int, per_qp: float) -> int:
        """Take every j-th QP of a stream pass, given a projected ``per_qp`` [s]."""
        if not math.isfinite(per_qp) or per_qp * problems <= self.xval_budget:
            return 1
        return max(1, math.ceil(per_qp * problems / self.xval_budget))


@dataclass(frozen=True)
class Case:
    """One case; ``key`` names its record (scenario names only, never paths).

    Each name of the key (scenario, solver, a point's text value) is written with
    :func:`rmpbench.naming.key_part`: no ``__``, no ``=``, no ``_`` at either end, so the
    key splits at ``__`` into its parts and a point's ``NAME=value`` is the only part that
    holds ``=``: a key gives back its case, so no two cases share one (format
    :data:`rmpbench.naming.KEY_FORMAT`, in the fingerprint).
    """

    kind: Kind
    scenario: str
    solver: str = ""
    tier: str = ""
    point: Point = field(default_factory=Point)
    repeat: int = 0
    timed: bool = True

    @property
    def key(self) -> str:
        scenario = key_part(self.scenario)
        if self.kind == Kind.STREAM:
            parts = [scenario, *_point_parts(self.point.scenario_part())]
        elif self.kind == Kind.XVAL:
            parts = [scenario, key_part(self.solver), *_point_parts(self.point)]
        else:
            parts = [scenario, key_part(self.solver), key_part(self.tier)]
            parts += [*_point_parts(self.point), f"r{self.repeat}"]
        return KEY_SEPARATOR.join([str(self.kind), *parts])

    @property
    def stream_key(self) -> str:
        """The key of the stream case this case reads (xval)."""
        return Case(Kind.STREAM, self.scenario, point=self.point.scenario_part()).key

    def fields(self) -> dict[str, Any]:
        """The record fields that name this case."""
        out: dict[str, Any] = {
            "kind": str(self.kind),
            "scenario": self.scenario,
            "solver": self.solver,
            "tier": str(self.tier),
            "repeat": self.repeat,
            "point": self.point.label,
            "key": self.key,
        }
        out.update({f"param {k}": v for k, v in self.point.items})
        return out


def _xval_status(status: np.ndarray) -> CaseStatus:
    """A pass's case status: n/a when the solver said it does not apply, else ok."""
    n_a = np.any(status == Status.NOT_APPLICABLE)
    return CaseStatus.NOT_APPLICABLE if n_a else CaseStatus.OK


def _point_parts(point: Point) -> list[str]:
    """A point's parts of a key: ``NAME=value``, the value written with key_part (a
    number's text is unchanged by it)."""
    out = []
    for part in point.key_parts:
        name, _, value = part.partition("=")
        out.append(f"{name}={key_part(value)}")
    return out


def stream_file(case: Case) -> str:
    """The file of the stream ``case`` reads or writes, relative to the run folder."""
    return f"streams/{case.stream_key.removeprefix('stream__')}.npz"


def steps_file(case: Case) -> str:
    """The per-step arrays of a track (repeat 0) or xval case, relative to the run folder:
    ``steps/KEY.npz`` (a track's key without its repeat), as unique as the keys."""
    key = case.key
    return f"steps/{key.removesuffix('__r0') if case.kind == Kind.TRACK else key}.npz"


def case_status(status: np.ndarray) -> CaseStatus:
    """A closed loop's case status from its per-step Status values (n/a when the solver
    said it does not apply)."""
    if np.any(status == Status.NOT_APPLICABLE):
        return CaseStatus.NOT_APPLICABLE
    if np.any(status == Status.NOT_RUN):
        return CaseStatus.TIME_LIMIT
    if np.any(status != Status.SOLVED):
        return CaseStatus.FAILED
    return CaseStatus.OK


# --------------------------------------------------------------------------- the kinds


def run_stream(s: CaseSettings, case: Case, source: ScenarioSource, _: Any = None) -> dict:
    """The stream of the case's scenario (at its scenario point), with verified optima."""
    sc = s.scenario(source, case.point)
    start = time.perf_counter()
    stream = subproblems(sc, stride=s.xval_stride)
    arrays = {"scenario": np.array(case.scenario)}
    arrays.update(stream.fields())
    row = {
        "status": CaseStatus.OK,
        "problems": len(stream),
        "active_fraction": stream.active_fraction,
        "seconds": time.perf_counter() - start,
        "steps": sc.steps,
        "tau": sc.tau,
        "form": sc.task.form,  # the QP class (rmpbench.task): the verdict is given per class
    }
    return {"row": row, "files": {stream_file(case): arrays}}


def compile_loops(sc: Scenario, solver: str, preset: str, tier: str, **settings: Any) -> float:
    """Compile (or load from numba's cache) what the loop of ``solver`` in ``tier`` runs,
    on the first steps of ``sc``, untimed; the time of one step [s] projected from a second
    pass (compiled tier: the loop with the per-step clock), once the first has loaded
    everything."""
    run = {"preset": preset, "tier": tier, "max_steps": WARM_STEPS, **settings}
    track(sc, solver, **run)
    again = track(sc, solver, record_times=tier == Tier.COMPILED, **run)
    return again.total_time / max(1, again.steps)


def _loop_row(tr: Trajectory, total_steps: int) -> dict[str, Any]:
    row = {k: v for k, v in tr.metrics().items() if k != "drift"}
    row["steps"] = tr.steps
    row["steps_total"] = total_steps
    row["sampled"] = tr.steps < total_steps
    if row["sampled"]:  # the drift of a path not closed is no drift
        for k in [k for k in row if k.startswith("drift")]:
            row[k] = np.nan
    internal = tr.internal_time
    known = np.isfinite(internal)
    # the solver's own clock summed over the steps it timed (NaN where it has no clock)
    row["internal_total"] = float(np.sum(internal[known])) if known.all() else np.nan
    row["clock"] = tr.extras.get("clock")  # whose clock it is (rmpbench.words.Clock)
    row.update({f"internal_{k}": v for k, v in percentiles(internal).items()})
    row["status"] = case_status(tr.status)
    row["message"] = tr.message
    return row


def _timed_loop(s: CaseSettings, case: Case, sc: Scenario, **run: Any) -> Trajectory:
    """The loop of a track case within ``s.loop_budget`` (``run``: track's arguments).

    Repeat 0 of the compiled tier times every step: in a second pass after the untimed
    one (the clock costs some 40 ns a step, so the loop's total time comes from the untimed
    pass) when both fit the budget (:meth:`CaseSettings.one_timed_pass`), else in its one
    pass. A first pass that stopped at its budget gets no second pass (its latencies are
    NaN); a second pass that stops at its budget leaves NaN on the steps it did not time.
    """
    per_step = run.pop("per_step")
    compiled0 = case.tier == Tier.COMPILED and case.repeat == 0
    one_pass = compiled0 and s.one_timed_pass(run["max_steps"], per_step)
    tr = track(
        sc,
        case.solver,
        time_limit=s.case_time_limit,
        budget=s.loop_budget,
        record_times=one_pass,
        **run,
    )
    if compiled0 and not one_pass and tr.steps == run["max_steps"]:
        timed = track(sc, case.solver, record_times=True, budget=s.loop_budget, **run)
        tr.step_time = np.full(tr.steps, np.nan)
        tr.step_time[: timed.steps] = timed.step_time
    return tr


def run_track(s: CaseSettings, case: Case, source: ScenarioSource, _: Any = None) -> dict:
    """One closed loop within the run's loop budget (see :func:`_timed_loop`); repeat 0
    also keeps its per-step arrays."""
    sc = s.scenario(source, case.point)
    preset = case.point.preset(s.preset)
    settings = case.point.solver_settings()
    per_step = compile_loops(sc, case.solver, preset, case.tier, **settings)  # untimed
    steps = s.loop_steps(sc.steps, per_step, case.tier)
    run = {"preset": preset, "tier": case.tier, "max_steps": steps, **settings}
    tr = _timed_loop(s, case, sc, per_step=per_step, **run)
    row = _loop_row(tr, sc.steps)
    row.update({f"latency_{k}": v for k, v in percentiles(tr.step_time).items()})
    row["tau"] = sc.tau
    row["preset"] = preset
    row["measured_seconds"] = tr.total_time  # [s] the timed loop's own (rmpbench.timeline)
    files = {}
    if case.repeat == 0:
        files[steps_file(case)] = {
            "t": tr.t,
            **{k: getattr(tr, k) for k in ("theta", "theta_dot", "r_desired", "r_actual")},
            **{k: getattr(tr, k) for k in ("status", "iterations", "step_time", "internal_time")},
            **{k: getattr(tr, k) for k in ("q_min", "q_max", "qd_min", "qd_max")},
        }
    return {"row": row, "files": files}


def stream_of(result: Any, case: Case) -> SubproblemStream:
    """The stream in a stream case's result (a Ref's value)."""
    files = result.get("files", {}) if isinstance(result, dict) else {}
    arrays = files.get(stream_file(case))
    if arrays is None:
        message = result.get("row", {}).get("message", "") if isinstance(result, dict) else ""
        raise RuntimeError(f"the subproblem stream of {case.scenario} is missing ({message})")
    return SubproblemStream.from_fields(str(arrays["scenario"]), arrays)


def run_xval(s: CaseSettings, case: Case, source: ScenarioSource, stream_result: Any) -> dict:
    """The solver over the stream, warm-started in sequence, scored against x*: every
    answer with an x is measured, whatever its status (per QP in the steps file, x_error
    inf where there is no x; see :meth:`rmpbench.stream.AlongResult.summary`)."""
    stream = stream_of(stream_result, case)
    preset = case.point.preset(s.preset)
    settings = case.point.solver_settings()
    probe = solve_along(stream, case.solver, preset, warm=True, sel=slice(0, PROBE_QPS), **settings)
    every = s.xval_every(len(stream), float(np.median(probe.time_s)))
    sel = slice(None, None, every)
    run = {"warm": True, "sel": sel, "budget": s.xval_budget}
    along = solve_along(stream, case.solver, preset, **run, **settings)
    k_all = np.arange(len(stream))[sel]
    k = k_all[: along.status.shape[0]]  # the QPs solved before the budget ran out
    arr = {
        "k": k,
        "status": np.array([Status(v).label for v in along.status]),
        "passed": along.passed,
        "x_error": along.x_error,
        "objective_gap": along.objective_gap,
        "violation": along.violation,
        "time_s": along.time_s,
        "internal_s": along.internal_s,
        "iterations": along.iterations,
    }
    charged = np.where(along.passed, along.time_s, s.sgm_fail_time)
    internal = np.where(along.passed, along.internal_s, s.sgm_fail_time)
    row = {
        "status": _xval_status(along.status),
        "tier": along.tier,
        **along.summary(),  # errors over every answer with an x; answers_missing apart
        "stream_problems": len(stream),
        "sampled": every > 1 or k.size < k_all.size,
        "time_sgm": shifted_geometric_mean(charged, s.sgm_shift),
        "internal_sgm": shifted_geometric_mean(internal, s.sgm_shift)
        if np.isfinite(along.internal_s).any()
        else np.nan,
        "success_tol": along.success_tol,
        # [s] the pass's timed solves, summed (rmpbench.timeline)
        "measured_seconds": float(np.nansum(along.time_s)),
        "preset": preset,
        "message": along.message,
    }
    if not case.timed:  # an accuracy point: its times were taken beside other work
        untimed = ("time_median", "internal_median", "time_sgm", "internal_sgm")
        for col in (*untimed, "measured_seconds"):
            row[col] = np.nan
    return {"row": row, "files": {steps_file(case): arr}}


RUNNERS: dict[Kind, Callable[..., dict]] = {
    Kind.STREAM: run_stream,
    Kind.TRACK: run_track,
    Kind.XVAL: run_xval,
}


def run_case(s: CaseSettings, case: Case, source: ScenarioSource, stream: Any = None) -> dict:
    """Run one case (on a worker); never raises: an exception becomes status "error".

    ``stream`` is the stream case's result (xval cases only).
    """
    start = time.perf_counter()
    try:
        out = RUNNERS[case.kind](s, case, source, stream)
    except NotApplicable as exc:  # the solver does not apply to the scenario's QPs
        out = {"row": {"status": CaseStatus.NOT_APPLICABLE, "message": f"n/a: {exc}"}, "files": {}}
    except Exception as exc:
        error = {"status": CaseStatus.ERROR, "message": f"{type(exc).__name__}: {exc}"}
        error["traceback"] = traceback.format_exc(limit=5)
        out = {"row": error, "files": {}}
    row = out["row"]
    tier = row.get("tier")
    row.update(case.fields())
    if case.kind == Kind.XVAL and tier:
        row["tier"] = str(tier)
    row["status"] = str(row["status"])
    if case.solver:
        row["family"] = str(getattr(get_solver(case.solver), "family", ""))
    row["elapsed"] = time.perf_counter() - start
    return out


def jit_warm_up(scenarios: tuple[Scenario, ...], solver: str, preset: str) -> dict[str, Any]:
    """Compile what ``solver``'s cases run (closed loop with and without the per-step clock,
    python-api solve, stream kernel) on the first steps of each of ``scenarios`` (one per
    QP class of the run: each class has its own specialisations), so that numba's cache
    holds it when the timed cases start. Untimed; never raises."""
    start = time.perf_counter()
    row: dict[str, Any] = {"status": CaseStatus.OK, "message": ""}
    skipped = []  # the classes the solver does not apply to (dual-newton: a dense H)
    for scenario in scenarios:
        try:
            compile_loops(scenario, solver, preset, Tier.COMPILED)
            compile_loops(scenario, solver, preset, Tier.PYTHON_API)
            solve_along(subproblems(scenario, max_steps=WARM_STEPS), solver, preset, warm=True)
        except NotApplicable as exc:
            skipped.append(f"{scenario.name}: n/a: {exc}")
        except Exception as exc:
            row = {"status": CaseStatus.ERROR, "message": f"{type(exc).__name__}: {exc}"}
            break
    if len(skipped) == len(scenarios):
        row = {"status": CaseStatus.NOT_APPLICABLE, "message": "; ".join(skipped)}
    row.update(kind=Kind.WARMUP, scenario=scenarios[0].name, solver=solver, tier="", repeat=0)
    row["status"], row["kind"] = str(row["status"]), str(row["kind"])
    row["key"] = f"{Kind.WARMUP}__{solver}"
    row["elapsed"] = time.perf_counter() - start
    return {"row": row, "files": {}}


def has_kernel(solver: str) -> bool:
    """Whether ``solver`` runs in the compiled tier."""
    return bool(getattr(get_solver(solver), "has_kernel", False))


def settings_dict(s: CaseSettings) -> dict[str, Any]:
    """The case settings as a flat dict (config.json, the fingerprint)."""
    return asdict(s)
