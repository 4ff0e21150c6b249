"""The case matrix of a run, the cases themselves, and their execution into the results store.

A run is a list of independent cases:

- ``stream``: the subproblem stream of a scenario with its verified optima (needed by xval);
  untimed;
- ``track``: one closed-loop run of a scenario with a solver in one timing tier (repeated
  for timing): "compiled" for solvers with a kernel (no Python per step), "python-api" for
  every solver (one solve_qp call per step; the solver's own clock is recorded beside it,
  the "solver-internal" tier); timed;
- ``xval``: a solver on the identical subproblem stream, every answer compared with x*;
  timed (its per-QP solve times are reported).

The cases run on dask workers (:mod:`rmpbench.engine`): timed ones one at a time per host on
the worker with the ``timing`` resource, untimed ones (streams, and the JIT warm-up of each
compiled solver, so that the timing worker loads kernels from numba's cache instead of
compiling them) on the others. Workers return their results; the client writes each finished
case at once into the store (:mod:`rmpbench.store`: atomic writes, a settings fingerprint on
every record). ``resume`` runs only the cases not finished: missing, unreadable, or ended in
"error". A case that raises is recorded with status "error" and its message; a case whose
worker dies is retried once, then recorded as "error"; the run goes on.
"""

from __future__ import annotations

import platform
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.data import data_dir, read_toml
from rmpbench.metrics import percentiles, shifted_geometric_mean
from rmpbench.registry import get_solver
from rmpbench.scenario import Scenario, ScenarioSource, scenario_source, with_changes
from rmpbench.status import Status
from rmpbench.store import Store
from rmpbench.stream import SubproblemStream, solve_along, subproblems
from rmpbench.tracking import COMPILED, PYTHON_API, track

_RUN_KEYS = {
    "repeats": int,
    "backend_repeats": int,
    "track_families": list,
    "xval_stride": int,
    "case_time_limit": float,
    "sgm_shift": float,
    "sgm_fail_time": float,
    "tau": float,
    "min_steps": int,
}

#: RunConfig fields that determine results (part of the settings fingerprint).
_FINGERPRINTED = (
    "repeats",
    "backend_repeats",
    "xval_stride",
    "case_time_limit",
    "sgm_shift",
    "sgm_fail_time",
    "tau",
    "min_steps",
    "quick",
)


def load_run_settings(name: str = "default") -> dict[str, Any]:
    """Read solvers/run/<name>.toml (the run's own settings)."""
    path = data_dir("solvers") / "run" / f"{name}.toml"
    raw = read_toml(path).get("run", {})
    unknown = set(raw) - set(_RUN_KEYS)
    if unknown:
        raise ValueError(f"{path}: [run] has unknown keys {sorted(unknown)}")
    return {k: _RUN_KEYS[k](v) for k, v in raw.items()}


@dataclass(frozen=True)
class Case:
    """One unit of work; ``key`` names its record (scenario names only, never paths)."""

    kind: str
    scenario: str
    solver: str = ""
    tier: str = ""
    repeat: int = 0

    @property
    def key(self) -> str:
        if self.kind == "stream":
            return f"stream__{self.scenario}"
        if self.kind == "xval":
            return f"xval__{self.scenario}__{self.solver}"
        return f"track__{self.scenario}__{self.solver}__{self.tier}__r{self.repeat}"

    @property
    def timed(self) -> bool:
        """Whether the case measures times (then it runs alone on its host's timing worker)."""
        return self.kind != "stream"

    def fields(self) -> dict[str, Any]:
        """The record fields that name this case."""
        return {**asdict(self), "key": self.key}


@dataclass
class RunConfig:
    """Everything a run needs, stored with its results.

    ``scenarios`` are names from the catalogue or paths of .toml files; a path is replaced
    by the file's stem (the scenario's name in keys and tables) and kept in
    ``scenario_files``. ``jobs`` and ``scheduler`` say where the cases run (a local cluster
    of ``jobs`` workers, or an existing dask scheduler); they do not change the results.
    """

    scenarios: list[str]
    solvers: list[str]
    preset: str = "paper"
    out: str = "reports/latest"
    repeats: int = 5
    backend_repeats: int = 1
    track_solvers: list[str] = field(default_factory=list)
    xval_stride: int = 10
    case_time_limit: float = 120.0
    sgm_shift: float = 1e-5
    sgm_fail_time: float = 1e-1
    tau: float | None = None
    min_steps: int = 20
    jobs: int = 1
    quick: bool = False
    scheduler: str | None = None
    worker_timeout: float | None = None
    scenario_files: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names: list[str] = []
        files = dict(self.scenario_files)
        for spec in self.scenarios:
            path = Path(spec)
            if path.suffix == ".toml":
                name, where = path.stem, str(path.resolve())
            else:
                name, where = str(spec), files.get(str(spec), "")
            if name in names:
                if files.get(name, "") != where:
                    raise ValueError(
                        f"scenarios: two scenarios named {name!r} "
                        f"({files.get(name) or 'the catalogue'} and {where or 'the catalogue'})"
                    )
                continue
            names.append(name)
            if where:
                files[name] = where
        self.scenarios = names
        self.scenario_files = files

    def sources(self) -> dict[str, ScenarioSource]:
        """Every scenario's file as read now (name → source)."""
        out = {}
        for name in self.scenarios:
            src = scenario_source(self.scenario_files.get(name, name))
            out[name] = ScenarioSource(name=name, where=src.where, data=src.data)
        return out

    def cases(self) -> list[Case]:
        """The case matrix: streams first, then closed loops, then cross-validation.

        A solver with a compiled kernel runs ``repeats`` closed loops in the compiled tier
        and ``backend_repeats`` in the python-api tier; any other solver runs
        ``backend_repeats`` in the python-api tier.
        """
        out = [Case("stream", s) for s in self.scenarios]
        for s in self.scenarios:
            for solver in self.track_solvers:
                if _has_kernel(solver):
                    out += [Case("track", s, solver, COMPILED, r) for r in range(self.repeats)]
                reps = self.backend_repeats
                out += [Case("track", s, solver, PYTHON_API, r) for r in range(reps)]
        out += [Case("xval", s, solver) for s in self.scenarios for solver in self.solvers]
        return out


def _has_kernel(solver: str) -> bool:
    return bool(getattr(get_solver(solver), "has_kernel", False))


# --------------------------------------------------------------------- scenario settings


def quick_tau(scenario: Scenario, tau: float, min_steps: int) -> float:
    """The control step of a ``--quick`` run: ``tau``, but never so coarse that the scenario
    has fewer than ``min_steps`` steps, and never finer than the scenario's own τ."""
    return max(scenario.tau, min(tau, scenario.T / max(1, min_steps)))


def run_scenario(config: RunConfig, source: ScenarioSource) -> Scenario:
    """The scenario as the run uses it (with the quick control step, when set)."""
    sc = source.load()
    if config.tau is not None:
        sc = with_changes(sc, tau=quick_tau(sc, config.tau, config.min_steps))
    if sc.steps < 1:
        raise ValueError(f"{source.where}: T = {sc.T} s at τ = {sc.tau} s gives no control step")
    return sc


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k in sorted(value):
            _flatten(f"{prefix}.{k}" if prefix else str(k), value[k], out)
    else:
        out[prefix] = value


def run_settings(config: RunConfig, sources: dict[str, ScenarioSource]) -> dict[str, Any]:
    """Every value that determines a run's results, flat (name → value): each scenario file's
    SHA-256 with its T, τ, λ, κ, ν as run; the preset's values; the run's repeats and other
    settings; the solver lists; package versions and rmpbench's version. Its
    :func:`rmpbench.store.fingerprint` is the run's settings fingerprint."""
    from rmpbench.environment import package_versions
    from rmpbench.presets import load_preset

    s: dict[str, Any] = {}
    for name in config.scenarios:
        sc = run_scenario(config, sources[name])
        head = f"scenario {name}"
        s[f"{head}: file sha256"] = sources[name].sha256
        for key, value in (("T", sc.T), ("tau", sc.tau), ("lambda", sc.lam)):
            s[f"{head}: {key}"] = value
        s[f"{head}: kappa"] = sc.kappa
        s[f"{head}: nu"] = sc.nu
    preset = asdict(load_preset(config.preset))
    s["preset"] = config.preset
    flat: dict[str, Any] = {}
    _flatten("", {k: v for k, v in preset.items() if k not in ("name", "description")}, flat)
    s.update({f"preset {k}": v for k, v in flat.items()})
    for key in _FINGERPRINTED:
        s[f"run {key}"] = getattr(config, key)
    s["solvers"] = list(config.solvers)
    s["solvers in closed loop"] = list(config.track_solvers)
    s.update({f"version {k}": v for k, v in package_versions().items()})
    s["version python"] = platform.python_version()
    return s


# ----------------------------------------------------------------- the cases (worker side)


def _run_stream(config: RunConfig, case: Case, source: ScenarioSource, _stream: Any) -> dict:
    sc = run_scenario(config, source)
    start = time.perf_counter()
    stream = subproblems(sc, stride=config.xval_stride)
    arrays = {"scenario": np.array(case.scenario)}
    arrays.update({k: v for k, v in stream.__dict__.items() if k != "scenario"})
    row = {
        "status": "ok",
        "problems": len(stream),
        "active_fraction": stream.active_fraction,
        "seconds": time.perf_counter() - start,
    }
    return {"row": row, "files": {stream_file(case.scenario): arrays}}


def stream_file(scenario: str) -> str:
    """The stream's file, relative to the run folder."""
    return f"streams/{scenario}.npz"


#: Steps of the untimed passes that compile a solver's kernels before its timed runs.
WARM_STEPS = 20


def _warm(sc: Scenario, solver: str, preset: str) -> None:
    """Compile (or load from numba's cache) a solver's closed loop, with and without the
    per-step clock, on the first steps of ``sc``; untimed."""
    track(sc, solver, preset=preset, tier=COMPILED, max_steps=WARM_STEPS)
    track(sc, solver, preset=preset, tier=COMPILED, record_times=True, max_steps=WARM_STEPS)


def _run_track(config: RunConfig, case: Case, source: ScenarioSource, _stream: Any) -> dict:
    sc = run_scenario(config, source)
    compiled = case.tier == COMPILED
    if compiled:
        _warm(sc, case.solver, config.preset)  # outside the timed loop
    tr = track(
        sc, case.solver, preset=config.preset, tier=case.tier, time_limit=config.case_time_limit
    )
    row = {k: v for k, v in tr.metrics().items() if k != "drift"}
    if compiled and case.repeat == 0:
        # per-step latency from a second, timed pass (the clock costs some 40 ns a step, so
        # the trajectory's total time above comes from the untimed pass)
        timed = track(sc, case.solver, preset=config.preset, tier=COMPILED, record_times=True)
        tr.step_time = timed.step_time
    row.update({f"latency_{k}": v for k, v in percentiles(tr.step_time).items()})
    internal = tr.internal_time
    known = np.isfinite(internal)
    # the solver's own clock summed over the steps it timed (NaN where it has no clock)
    row["internal_total"] = float(np.sum(internal[known])) if known.all() else np.nan
    row.update({f"internal_{k}": v for k, v in percentiles(internal).items()})
    row["status"] = (
        "time_limit" if "time limit" in tr.message else ("failed" if tr.failed else "ok")
    )
    row["message"] = tr.message
    row["steps"] = sc.steps
    row["tau"] = sc.tau
    files = {}
    if case.repeat == 0:
        files[f"steps/{case.scenario}__{case.solver}__{case.tier}.npz"] = {
            "t": tr.t,
            "theta": tr.theta,
            "theta_dot": tr.theta_dot,
            "r_desired": tr.r_desired,
            "r_actual": tr.r_actual,
            "status": tr.status,
            "iterations": tr.iterations,
            "step_time": tr.step_time,
            "internal_time": tr.internal_time,
            "q_min": tr.q_min,
            "q_max": tr.q_max,
            "qd_min": tr.qd_min,
            "qd_max": tr.qd_max,
        }
    return {"row": row, "files": files}


def _stream_of(result: Any, scenario: str) -> SubproblemStream:
    arrays = (
        None if not isinstance(result, dict) else result.get("files", {}).get(stream_file(scenario))
    )
    if arrays is None:
        message = (result or {}).get("row", {}).get("message", "") if result else ""
        raise RuntimeError(f"the subproblem stream of {scenario} is missing ({message})")
    fields = dict(arrays)
    fields["scenario"] = str(fields["scenario"])
    return SubproblemStream(**fields)


def _run_xval(config: RunConfig, case: Case, source: ScenarioSource, stream_result: Any) -> dict:
    stream = _stream_of(stream_result, case.scenario)
    along = solve_along(stream, case.solver, config.preset, warm=True)
    arr = {
        "k": np.arange(len(stream)),
        "status": np.array([Status(s).label for s in along.status]),
        "passed": along.passed,
        "x_error": along.x_error,
        "objective_gap": along.objective_gap,
        "violation": along.violation,
        "time_s": along.time_s,
        "internal_s": along.internal_s,
        "iterations": along.iterations,
    }
    summary = along.summary()
    charged = np.where(along.passed, along.time_s, config.sgm_fail_time)
    internal = np.where(along.passed, along.internal_s, config.sgm_fail_time)
    row = {
        "status": "ok",
        "tier": along.tier,
        **summary,
        "time_sgm": shifted_geometric_mean(charged, config.sgm_shift),
        "internal_sgm": shifted_geometric_mean(internal, config.sgm_shift)
        if np.isfinite(along.internal_s).any()
        else np.nan,
        "success_tol": along.success_tol,
        "message": along.message,
    }
    return {"row": row, "files": {f"steps/xval__{case.scenario}__{case.solver}.npz": arr}}


_RUNNERS: dict[str, Callable[..., dict]] = {
    "stream": _run_stream,
    "track": _run_track,
    "xval": _run_xval,
}


def run_case(
    config: RunConfig, case: Case, source: ScenarioSource, stream: Any = None
) -> dict[str, Any]:
    """Run one case (on a worker); never raises: an exception becomes status "error".

    Returns {"row": the case's record, "files": {path in the run folder: arrays}}; the
    client stores both. ``stream`` is the stream case's result (xval cases only).
    """
    start = time.perf_counter()
    try:
        out = _RUNNERS[case.kind](config, case, source, stream)
    except Exception as exc:
        out = {
            "row": {
                "status": "error",
                "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=5),
            },
            "files": {},
        }
    row = out["row"]
    row.update(asdict(case))
    row["key"] = case.key
    if case.kind != "xval" or "tier" not in row:
        row["tier"] = case.tier
    row["elapsed"] = time.perf_counter() - start
    return out


def warm_up(scenario: Scenario, solver: str, preset: str) -> dict[str, Any]:
    """Compile what ``solver``'s cases run (closed loop with and without the per-step clock,
    python-api solve, stream kernel) on the first steps of ``scenario``, so that numba's
    cache holds it when the timed cases start. Untimed; never raises."""
    start = time.perf_counter()
    row: dict[str, Any] = {"status": "ok", "message": ""}
    try:
        _warm(scenario, solver, preset)
        track(scenario, solver, preset=preset, tier=PYTHON_API, max_steps=WARM_STEPS)
        stream = subproblems(scenario, max_steps=WARM_STEPS)
        solve_along(stream, solver, preset, warm=True)
    except Exception as exc:
        row = {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
    row.update(kind="warmup", scenario=scenario.name, solver=solver, tier="", repeat=0)
    row["key"] = f"warmup__{solver}"
    row["elapsed"] = time.perf_counter() - start
    return {"row": row, "files": {}}


def warm_up_tasks(scenario: Scenario, solvers: list[str], preset: str) -> tuple[list, tuple]:
    """Untimed warm-up tasks for the solvers with a compiled kernel, and the keys every timed
    task waits for (all of them: numba compiling on the other core slowed a compiled loop on
    this one up to 1.9×, E47 on five_star_joint5_limit, while plain computing did not)."""
    from rmpbench.engine import Task

    tasks = []
    for solver in sorted({s for s in solvers if _has_kernel(s)}):
        tasks.append(Task(f"warmup__{solver}", warm_up, (scenario, solver, preset), timed=False))
    return tasks, tuple(t.key for t in tasks)


# --------------------------------------------------------------- execution (client side)


def finished_keys(out: str | Path, fingerprint: str | None = None) -> set[str]:
    """Keys of the cases finished under ``out``: readable, complete and not ended in
    "error" (of ``fingerprint``, when given)."""
    return Store(out).done_keys(fingerprint)


def load_cases(out: str | Path) -> list[dict]:
    """Every readable case record under ``out`` (an unreadable one is skipped with a warning
    naming its file)."""
    return Store(out).records()


def _custom_solvers(names: list[str]) -> dict[str, Any]:
    """Solvers registered from outside rmpbench: sent to the workers with the cases."""
    out = {}
    for name in names:
        entry = get_solver(name)
        if not type(entry).__module__.startswith("rmpbench"):
            out[name] = entry
    return out


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _version_mismatch(worker: dict, settings: dict[str, Any]) -> str:
    theirs = worker.get("versions") or {}
    bad = [
        f"{pkg} {theirs.get(pkg)} (worker) vs {settings.get(f'version {pkg}')} (client)"
        for pkg in theirs
        if f"version {pkg}" in settings and theirs.get(pkg) != settings[f"version {pkg}"]
    ]
    if not bad:
        return ""
    return (
        f"worker {worker.get('worker')} on {worker.get('host')} runs other versions than the "
        f"run's settings: {', '.join(bad)}; install the same versions on every worker"
    )


def _plan(
    config: RunConfig,
    todo: list[Case],
    sources: dict[str, ScenarioSource],
    store: Store,
    done: set[str],
    engine: Any,
) -> list[Any]:
    """The engine's tasks for ``todo``: JIT warm-ups (when there are workers for untimed
    work), streams, closed loops, cross-validation (after its stream). Timed tasks wait for
    every warm-up, so that no compilation runs beside them."""
    from rmpbench.engine import Ref, Task

    _, untimed = engine.workers()
    tasks: list[Task] = []
    all_warm: tuple[str, ...] = ()
    if untimed and todo:
        first = run_scenario(config, sources[todo[0].scenario])
        tasks, all_warm = warm_up_tasks(first, [c.solver for c in todo if c.timed], config.preset)
    for kind in ("stream", "track", "xval"):
        for c in todo:
            if c.kind != kind:
                continue
            args: tuple = (config, c, sources[c.scenario])
            if kind == "xval":
                ref = Ref(Case("stream", c.scenario).key)
                if ref.key in done:
                    stored = store.load_stream(c.scenario)
                    engine.provide(ref.key, {"files": {stream_file(c.scenario): stored}})
                args = (*args, ref)
            after = all_warm if c.timed else ()  # no compiling beside a timed case
            limit = config.case_time_limit
            tasks.append(
                Task(c.key, run_case, args, timed=c.timed, after=after, info=c, time_limit=limit)
            )
    return tasks


class _Recorder:
    """The client's side of each finished task: the record with its metadata, into the store."""

    def __init__(
        self,
        store: Store,
        settings: dict[str, Any],
        meta: dict[str, Any],
        progress: Callable[[Case, dict], None] | None,
    ) -> None:
        self.store, self.settings, self.meta, self.progress = store, settings, meta, progress
        self.rows: list[dict] = []

    def __call__(self, task: Any, result: Any) -> None:
        from rmpbench.engine import TaskFailed, TaskTimedOut
        from rmpbench.words import CaseStatus

        case: Case | None = task.info
        if isinstance(result, TaskFailed):
            if case is None:  # a warm-up: the timed cases compile for themselves
                return
            status = CaseStatus.TIME_LIMIT if isinstance(result, TaskTimedOut) else "error"
            row = {"status": str(status), "message": str(result), **case.fields()}
            files: dict = {}
        else:
            row, files = dict(result["row"]), result.get("files", {})
            worker = result.get("worker", {})
            mismatch = _version_mismatch(worker, self.settings)
            if mismatch:
                row.update(status="error", message=mismatch)
                files = {}
            row.update({k: v for k, v in worker.items() if k != "versions"})
        row.update(self.meta)
        row["timed"] = bool(task.timed)
        row["finished"] = _now()
        self.store.write_case(row, files)
        if case is not None:
            self.rows.append(row)
            if self.progress:
                self.progress(case, row)


def execute(
    config: RunConfig,
    *,
    resume: bool = False,
    progress: Callable[[Case, dict], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run every case not yet finished (all of them unless ``resume``) and store each one.

    ``progress`` is called with (case, row) after each case is stored; ``announce`` with a
    line saying where the cases run. Cases run on a local cluster of ``config.jobs``
    workers, or on ``config.scheduler``. Returns the rows of the cases run.

    Raises:
        rmpbench.store.StoreError: the folder holds results of other settings, cannot be
            written, or is in use (nothing is run).
        rmpbench.engine.EngineError: no scheduler, or no worker with the timing resource.
    """
    sources = config.sources()
    return run_in_store(
        config.out,
        run_settings(config, sources),
        asdict(config),
        config.solvers,
        config.cases(),
        config.jobs,
        config.scheduler,
        lambda todo, done, store, engine: _plan(config, todo, sources, store, done, engine),
        resume=resume,
        progress=progress,
        announce=announce,
        worker_timeout=config.worker_timeout,
    )


def run_in_store(
    out: str,
    settings: dict[str, Any],
    config: dict[str, Any],
    solvers: list[str],
    cases: list,
    jobs: int,
    scheduler: str | None,
    plan: Callable[[list, set[str], Store, Any], list[Any]],
    *,
    resume: bool,
    progress: Callable | None,
    announce: Callable[[str], None] | None,
    need_timing: bool = True,
    worker_timeout: float | None = None,
) -> list[dict]:
    """What a run and a sweep share: check the solver names, open the store of ``out`` with
    the settings fingerprint (refusing other settings), and run the cases not finished on
    the engine (``plan(todo, done, store, engine)`` makes their tasks), each stored as it
    finishes. Returns the rows of the cases run."""
    from rmpbench.engine import Engine
    from rmpbench.environment import environment

    for solver in solvers:
        get_solver(solver)
    store = Store(out)
    env = environment()
    fp = store.open(settings, config=config, environment=env, keep_environment=resume)
    meta = {
        "fingerprint": fp,
        "rmpbench_version": settings.get("version rmpbench"),
        "git_commit": env.get("git_commit"),
    }
    recorder = _Recorder(store, settings, meta, progress)
    try:
        done = store.done_keys(fp) if resume else set()
        todo = [c for c in cases if c.key not in done]
        with Engine(jobs, scheduler, need_timing, worker_timeout) as engine:
            if announce:
                announce(engine.describe())
            tasks = plan(todo, done, store, engine)
            engine.run(tasks, recorder, custom_solvers=_custom_solvers(solvers))
    finally:
        store.close()
    return recorder.rows
