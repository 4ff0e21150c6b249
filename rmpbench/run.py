"""A run: its configuration, its case matrix, and its execution into the results store.

A run and a sweep are the same thing here: a :class:`RunConfig` holds one or more
:class:`CaseSet` s (scenarios × solvers × grid points, and what runs for each); the run's
own set is the empty point at the run's preset, the paper's comparison and the
time–accuracy front are sets at other points (:mod:`rmpbench.run_config` builds them), and a
sweep is one set over a grid. :func:`execute` plans the cases on the engine
(:mod:`rmpbench.engine`): JIT warm-ups and streams untimed, closed loops and
cross-validation timed, one at a time per host, every task under the case time limit (a
solver whose warm-up reached it has its timed cases failed with that reason, unrun);
workers return results, and the client writes each finished case at once into the store
(:mod:`rmpbench.store`: atomic writes, a settings fingerprint on every record). ``resume``
runs only the cases not finished.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from typing import Any

from rmpbench.cases import Case, CaseSettings, Kind, has_kernel, jit_warm_up, run_case, stream_file
from rmpbench.errors import ConfigError
from rmpbench.grid import SOLVER_PARAMS, Point
from rmpbench.registry import get_solver
from rmpbench.scenario import ScenarioSource
from rmpbench.scenario_set import ScenarioSet
from rmpbench.store import Store
from rmpbench.words import CaseStatus, Tier


@dataclass(frozen=True)
class CaseSet:
    """scenarios × solvers × points, and what runs for each.

    Attributes:
        name: what the set is for ("run", "paper", "front", "sweep").
        scenarios: scenario names (of the run's ScenarioSet).
        loop_solvers: solvers run in closed loop; xval_solvers: on the stream.
        points: the grid points (the empty point: the run's own settings).
        repeats: closed loops per point in the compiled tier; backend_repeats: in the
            python-api tier.
        both_tiers: a solver with a kernel runs in the compiled and the python-api tier
            (else in the compiled tier only; a solver without one always in python-api).
        timed_loops, timed_xval: whether those cases measure times (then they run alone
            on their host's timing worker); an untimed xval gives accuracy only.
    """

    name: str
    scenarios: tuple[str, ...]
    loop_solvers: tuple[str, ...] = ()
    xval_solvers: tuple[str, ...] = ()
    points: tuple[Point, ...] = (Point(),)
    repeats: int = 1
    backend_repeats: int = 1
    both_tiers: bool = True
    timed_loops: bool = True
    timed_xval: bool = True

    def _tiers(self, solver: str) -> list[tuple[Tier, int]]:
        if not has_kernel(solver):
            return [(Tier.PYTHON_API, self.backend_repeats)]
        if self.both_tiers:
            return [(Tier.COMPILED, self.repeats), (Tier.PYTHON_API, self.backend_repeats)]
        return [(Tier.COMPILED, self.repeats)]

    def cases(self, preset: str) -> list[Case]:
        """Streams, closed loops and cross-validation of the set (points normalised)."""
        out: list[Case] = []
        for sc in self.scenarios:
            for point in self.points:
                for solver in self.loop_solvers:
                    p = normalised(point, solver, preset)
                    for tier, reps in self._tiers(solver):
                        out += [
                            Case(Kind.TRACK, sc, solver, tier, p, r, self.timed_loops)
                            for r in range(reps)
                        ]
                for solver in self.xval_solvers:
                    p = normalised(point, solver, preset)
                    out.append(Case(Kind.XVAL, sc, solver, "", p, 0, self.timed_xval))
        streams = [
            Case(Kind.STREAM, c.scenario, point=c.point.scenario_part(), timed=False)
            for c in out
            if c.kind == Kind.XVAL
        ]
        return streams + out


def normalised(point: Point, solver: str, preset: str) -> Point:
    """``point`` without what equals the run's own settings for ``solver`` (the run's
    preset; a tol or max_iter the preset gives that solver), so that a case at such a point
    is the run's own case, with its key."""
    from rmpbench.presets import load_preset

    point = point.without("preset", preset)
    given = load_preset(point.preset(preset)).settings_for(solver, get_solver(solver).family)
    for name in SOLVER_PARAMS:
        if name in given:
            point = point.without(name, given[name])
    return point


@dataclass
class RunConfig:
    """Everything a run needs, stored with its results (config.json).

    ``scenarios`` are names from the catalogue or paths of .toml files (see
    :class:`rmpbench.scenario_set.ScenarioSet`). ``jobs``, ``scheduler`` say where the cases
    run (a local cluster of ``jobs`` workers, or an existing dask scheduler), and
    ``worker_timeout`` how long an existing cluster may lack the workers the cases need;
    they do not change the results.
    """

    scenarios: list[str]
    case_sets: list[CaseSet]
    settings: CaseSettings = field(default_factory=CaseSettings)
    out: str = "reports/latest"
    kind: str = "run"
    verdict_success: float = 0.99
    grid: dict[str, list] | None = None
    jobs: int = 1
    scheduler: str | None = None
    worker_timeout: float | None = None
    scenario_files: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        chosen = ScenarioSet(self.scenarios)
        self.scenarios = chosen.names
        self.scenario_files = {**chosen.files, **self.scenario_files}
        for s in self.case_sets:
            unknown = set(s.scenarios) - set(self.scenarios)
            if unknown:
                raise ConfigError(f"case set {s.name}: scenarios {sorted(unknown)} not in the run")

    @property
    def preset(self) -> str:
        return self.settings.preset

    def sources(self) -> dict[str, ScenarioSource]:
        """Every scenario's file as read now (name → source)."""
        chosen = ScenarioSet([self.scenario_files.get(n, n) for n in self.scenarios])
        return chosen.sources()

    def check(self) -> dict[str, ScenarioSource]:
        """Read every scenario and build it at every point of every case set, before any
        worker starts; the sources. ValueError names the scenario and the point."""
        sources = self.sources()
        for s in self.case_sets:
            for point in dict.fromkeys(p.scenario_part() for p in s.points):
                for name in s.scenarios:
                    try:
                        self.settings.scenario(sources[name], point)
                    except ValueError as exc:
                        at = f" at {point.label}" if point else ""
                        raise ConfigError(f"scenario {name}{at}: {exc}") from None
        return sources

    def solvers(self) -> list[str]:
        """Every solver of the run, in order of first appearance."""
        names = [n for s in self.case_sets for n in (*s.loop_solvers, *s.xval_solvers)]
        return list(dict.fromkeys(names))

    def cases(self) -> list[Case]:
        """Every case once (a case two sets hold runs once): streams, loops, then xval."""
        unique: dict[str, Case] = {}
        for s in self.case_sets:
            for c in s.cases(self.preset):
                unique.setdefault(c.key, c)
        order = {Kind.STREAM: 0, Kind.TRACK: 1, Kind.XVAL: 2}
        return sorted(unique.values(), key=lambda c: order[c.kind])

    def record(self) -> dict[str, Any]:
        """The configuration as stored in config.json."""
        out = asdict(self)
        out["preset"] = self.preset
        main = self.case_sets[0] if self.case_sets else None
        out["solvers"] = list(main.xval_solvers) if main else []
        out["track_solvers"] = list(main.loop_solvers) if main else []
        out["repeats"] = main.repeats if main else 0
        out["backend_repeats"] = main.backend_repeats if main else 0
        out.update({k: v for k, v in asdict(self.settings).items() if k != "preset"})
        out["case_sets"] = [
            {**asdict(s), "points": [p.label for p in s.points]} for s in self.case_sets
        ]
        return out


# --------------------------------------------------------------- execution (client side)


def _one_per_class(config: RunConfig, sources: dict[str, ScenarioSource], todo: list[Case]):
    """The first scenario of ``todo`` of each QP class (equality, cost form), in order."""
    out: dict[str, Any] = {}
    for name in dict.fromkeys(c.scenario for c in todo):
        sc = config.settings.scenario(sources[name])
        out.setdefault(sc.task.form, sc)
    return tuple(out.values())


def _plan(config: RunConfig, sources: dict[str, ScenarioSource]):
    """``plan(todo, done, store, engine)``: the engine's tasks for the cases ``todo``."""
    from rmpbench.engine import Ref, Task

    def plan(todo: list[Case], done: set[str], store: Store, engine: Any) -> list[Task]:
        tasks: list[Task] = []
        limit = config.settings.case_time_limit  # every task's, warm-ups included
        warm: dict[str, str] = {}  # solver -> its warm-up's key
        if engine.workers()[1] and todo:
            first = _one_per_class(config, sources, todo)
            # in the order the timed cases come: the first solver's cases can start first
            solvers = dict.fromkeys(
                c.solver for c in todo if c.timed and c.solver and has_kernel(c.solver)
            )
            leaders: dict[str, str] = {}  # compile group -> its first warm-up's key
            for solver in solvers:
                args = (first, solver, config.preset)
                warm[solver] = f"warmup__{solver}"
                # a solver that shares its compiled code waits for the group's first
                # warm-up, then loads that code from numba's cache, not compiling it twice
                group = getattr(get_solver(solver), "compile_group", solver)
                lead = leaders.setdefault(group, warm[solver])
                wait = () if lead == warm[solver] else (lead,)
                task = Task(warm[solver], jit_warm_up, args, False, wait, time_limit=limit)
                tasks.append(task)
        # no timed case beside a compile: numba compiling on the other core slowed a compiled
        # loop up to 1.9x (docs/cluster.md); the warm-ups take both cores meanwhile
        after = tuple(warm.values())
        for c in todo:
            args: tuple = (config.settings, c, sources[c.scenario])
            if c.kind == Kind.XVAL:
                if c.stream_key in done:
                    stored = store.load_stream(c.stream_key.removeprefix("stream__"))
                    engine.provide(c.stream_key, {"files": {stream_file(c): stored}})
                args = (*args, Ref(c.stream_key))
            wait = after if c.timed else ()
            # a solver whose warm-up hung would hang its cases: they fail with its reason
            fate = (warm[c.solver],) if c.timed and c.solver in warm else ()
            task = Task(c.key, run_case, args, c.timed, wait, c, limit, shares_fate=fate)
            tasks.append(task)
        return tasks

    return plan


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


class Recorder:
    """The client's side of each finished task: the record with its metadata, into the store."""

    def __init__(
        self,
        store: Store,
        inputs: dict[str, Any],
        meta: dict[str, Any],
        progress: Callable[[Case, dict], None] | None,
    ) -> None:
        self.store, self.inputs, self.meta, self.progress = store, inputs, meta, progress
        self.rows: list[dict] = []

    def __call__(self, task: Any, result: Any) -> None:
        from rmpbench.engine import TaskFailed, TaskTimedOut

        case: Case | None = task.info
        if isinstance(result, TaskFailed):
            if case is None:  # a warm-up: the timed cases compile for themselves
                return
            timed_out = isinstance(result, TaskTimedOut)
            status = CaseStatus.TIME_LIMIT if timed_out else CaseStatus.ERROR
            row = {"status": str(status), "message": str(result), **case.fields()}
            files: dict = {}
        else:
            row, files = dict(result["row"]), result.get("files", {})
            worker = result.get("worker", {})
            mismatch = _version_mismatch(worker, self.inputs)
            if mismatch:
                row.update(status=str(CaseStatus.ERROR), message=mismatch)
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


def _custom_solvers(names: list[str]) -> dict[str, Any]:
    """Solvers a worker would not have by itself (registered in this process after the
    registry filled: ``register``, ``register_c_solver``, ``--solvers c:PATH``): sent to the
    workers with the cases. A worker loads the plug-ins of its own installation."""
    from rmpbench.registry import ADDED

    return {n: get_solver(n) for n in names if n in ADDED}


def execute(
    config: RunConfig,
    *,
    resume: bool = False,
    progress: Callable[[Case, dict], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run every case not yet finished (all of them unless ``resume``) and store each one.

    ``progress`` is called with (case, row) after each case is stored; ``announce`` with a
    line saying where the cases run. Returns the rows of the cases run.

    Raises:
        rmpbench.store.StoreError: the folder holds results of other settings, cannot be
            written, or is in use (nothing is run).
        rmpbench.engine.EngineError: no scheduler, or no worker with the timing resource.
    """
    from rmpbench.engine import Engine
    from rmpbench.environment import environment
    from rmpbench.fingerprint import fingerprint_inputs

    solvers = config.solvers()
    for solver in solvers:
        get_solver(solver)
    sources = config.check()
    inputs = fingerprint_inputs(config, sources)
    store = Store(config.out)
    env = environment()
    fp = store.open(inputs, config=config.record(), environment=env, keep_environment=resume)
    meta = {
        "fingerprint": fp,
        "rmpbench_version": inputs.get("version rmpbench"),
        "git_commit": env.get("git_commit"),
    }
    recorder = Recorder(store, inputs, meta, progress)
    try:
        done = store.done_keys(fp) if resume else set()
        todo = [c for c in config.cases() if c.key not in done]
        need_timing = any(c.timed for c in todo)
        with Engine(config.jobs, config.scheduler, need_timing, config.worker_timeout) as engine:
            if announce:
                announce(engine.describe())
            tasks = _plan(config, sources)(todo, done, store, engine)
            engine.run(tasks, recorder, custom_solvers=_custom_solvers(solvers))
    finally:
        store.close()
    return recorder.rows
