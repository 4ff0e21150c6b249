"""``rmpbench sweep``: closed loops over a grid of parameters, one tidy row per case.

Parameters (grid axes):

- scenario: ``lam`` (λ), ``tau`` (τ [s]), ``T`` [s], ``kappa`` (κ [1/s]), ``nu`` (ν [1/s]);
- solver settings: ``tol``, ``max_iter`` (passed to every solver of the sweep; a solver that
  does not take one records an error naming it), and ``preset``;
- robot parameters: ``robot.NAME`` (the robot's ``params``, e.g. ``robot.n`` of the planar
  arm).

Given on the command line (``--grid lam=0,2,4 --grid tau=0.01,0.02``) or in a TOML file::

    [sweep]
    scenarios = ["four_petals"]     # names or paths
    solvers = ["E47", "daqp"]
    preset = "paper"
    repeats = 1                     # closed loops per grid point
    timed = true                    # false: untimed, on every worker, no time columns

    [grid]
    lam = [0, 2, 4]
    tau = [0.01, 0.02]

Every case is one closed loop (:func:`rmpbench.tracking.track`) of a scenario with a solver
at one grid point. A timed sweep (the default) times the solvers, so its cases run one at a
time per host (on the worker with the ``timing`` resource); ``timed = false`` spreads them over
every worker and reports no times. The results go into the run folder's store (resumable like
a run) and into ``results/sweep.parquet`` (one row per case, every parameter a column, with
host, CPU, version, fingerprint and commit) and ``results/sweep.csv``, with one figure per
swept parameter (``figures/sweep_<param>.png``: drift, error and time per step against it,
median over the other parameters).
"""

from __future__ import annotations

import itertools
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rmpbench.data import read_toml
from rmpbench.scenario import Scenario, ScenarioSource, parse_scenario, scenario_source
from rmpbench.tracking import COMPILED, PYTHON_API, track

SCENARIO_PARAMS = {"lam": "lambda", "tau": "tau", "T": "T", "kappa": "kappa", "nu": "nu"}
SOLVER_PARAMS = {"tol": float, "max_iter": int}
_SWEEP_KEYS = {"scenarios", "solvers", "preset", "repeats", "timed", "case_time_limit"}
_TIME_COLUMNS = ("total_time", "us_per_step")


def _is_param(name: str) -> bool:
    return (
        name in SCENARIO_PARAMS
        or name in SOLVER_PARAMS
        or name == "preset"
        or (name.startswith("robot.") and len(name) > 6)
    )


def _valid_params() -> str:
    return ", ".join([*SCENARIO_PARAMS, *SOLVER_PARAMS, "preset", "robot.NAME"])


def _value(name: str, text: Any) -> Any:
    """A grid value of parameter ``name`` from its text (or TOML value)."""
    if name == "preset":
        return str(text)
    if isinstance(text, bool):
        raise ValueError(f"grid: {name} = {text!r} is not a number")
    try:
        number = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"grid: {name} = {text!r} is not a number") from None
    integral = (name in SOLVER_PARAMS and SOLVER_PARAMS[name] is int) or name.startswith("robot.")
    if integral and np.isfinite(number) and number == int(number):
        return int(number)
    return number


def parse_grid(items: list[str]) -> dict[str, list]:
    """``["lam=0,2,4", "tau=0.01,0.02"]`` → {"lam": [0.0, 2.0, 4.0], "tau": [0.01, 0.02]}.

    Raises:
        ValueError: no "=", an unknown parameter, an empty or non-numeric value.
    """
    grid: dict[str, list] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"grid: {item!r} is not NAME=V1,V2,...")
        parts = [v.strip() for v in values.split(",") if v.strip()]
        grid[name] = check_axis(name, parts)
    return grid


def check_axis(name: str, values: list) -> list:
    """The values of one grid axis, checked and converted."""
    if not _is_param(name):
        raise ValueError(f"grid: unknown parameter {name!r}; valid: {_valid_params()}")
    if not isinstance(values, list) or not values:
        raise ValueError(f"grid: {name} has no values")
    out = [_value(name, v) for v in values]
    if len(set(map(repr, out))) != len(out):
        raise ValueError(f"grid: {name} repeats a value ({values!r})")
    return out


@dataclass
class SweepSpec:
    """What a sweep runs: scenarios (names or paths) × solvers × the grid × repeats."""

    scenarios: list[str]
    solvers: list[str]
    grid: dict[str, list]
    preset: str = "paper"
    repeats: int = 1
    timed: bool = True
    case_time_limit: float = 120.0
    out: str = "reports/sweep"
    jobs: int = 1
    scheduler: str | None = None
    worker_timeout: float | None = None
    scenario_files: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.grid:
            raise ValueError("grid: a sweep needs at least one parameter (--grid NAME=V1,V2)")
        self.grid = {k: check_axis(k, list(v)) for k, v in self.grid.items()}
        if self.repeats < 1:
            raise ValueError(f"repeats: must be ≥ 1, got {self.repeats!r}")
        names: list[str] = []
        for spec in self.scenarios:
            path = Path(spec)
            name = path.stem if path.suffix == ".toml" else str(spec)
            if path.suffix == ".toml":
                self.scenario_files[name] = str(path.resolve())
            if name not in names:
                names.append(name)
        self.scenarios = names

    def sources(self) -> dict[str, ScenarioSource]:
        """Every scenario's file as read now (name → source)."""
        out = {}
        for name in self.scenarios:
            src = scenario_source(self.scenario_files.get(name, name))
            out[name] = ScenarioSource(name=name, where=src.where, data=src.data)
        return out

    def points(self) -> list[tuple[tuple[str, Any], ...]]:
        """Every grid point as ((name, value), ...), in the grid's order."""
        names = list(self.grid)
        return [
            tuple(zip(names, vals, strict=True)) for vals in itertools.product(*self.grid.values())
        ]

    def cases(self) -> list[SweepCase]:
        """scenario × solver × grid point × repeat."""
        return [
            SweepCase(sc, solver, point, r)
            for sc in self.scenarios
            for solver in self.solvers
            for point in self.points()
            for r in range(self.repeats)
        ]


def load_sweep_file(path: str | Path) -> dict[str, Any]:
    """The [sweep] settings and the [grid] of a sweep TOML file, as SweepSpec keywords.

    Raises:
        ValueError: not UTF-8, not TOML, unknown keys or parameters (naming the file).
    """
    raw = read_toml(path)
    where = str(path)
    unknown = set(raw) - {"sweep", "grid"}
    if unknown:
        raise ValueError(f"{where}: unknown table(s) {sorted(unknown)}; allowed: sweep, grid")
    head = raw.get("sweep", {})
    bad = set(head) - _SWEEP_KEYS
    if bad:
        raise ValueError(
            f"{where}: [sweep] has unknown key(s) {sorted(bad)}; allowed: {sorted(_SWEEP_KEYS)}"
        )
    out = dict(head)
    try:
        out["grid"] = {k: check_axis(k, v) for k, v in raw.get("grid", {}).items()}
    except ValueError as exc:
        raise ValueError(f"{where}: [grid] {exc}") from None
    return out


@dataclass(frozen=True)
class SweepCase:
    """One closed loop of the sweep."""

    scenario: str
    solver: str
    point: tuple[tuple[str, Any], ...]
    repeat: int = 0

    kind = "sweep"

    @property
    def key(self) -> str:
        params = "__".join(
            f"{k}={v!r}" if not isinstance(v, str) else f"{k}={v}" for k, v in self.point
        )
        return f"sweep__{self.scenario}__{self.solver}__{params}__r{self.repeat}"

    def fields(self) -> dict[str, Any]:
        """The record fields that name this case."""
        out: dict[str, Any] = {"kind": "sweep", "scenario": self.scenario, "solver": self.solver}
        out["repeat"] = self.repeat
        out["params"] = dict(self.point)
        out.update({f"param {k}": v for k, v in self.point})
        out["key"] = self.key
        return out


def sweep_scenario(source: ScenarioSource, point: dict[str, Any]) -> Scenario:
    """The scenario of ``source`` with the grid point's scenario and robot parameters."""
    raw = source.raw()
    head = raw.setdefault("scenario", {})
    robot = raw.setdefault("robot", {})
    for name, value in point.items():
        if name in SCENARIO_PARAMS:
            head[SCENARIO_PARAMS[name]] = value
        elif name.startswith("robot."):
            params = robot.setdefault("params", {})
            if not isinstance(params, dict):
                raise ValueError(f"{source.where}: [robot] params must be a table")
            params[name[6:]] = value
    return parse_scenario(raw, source.where, source.name)


def _tier(solver: str) -> str:
    from rmpbench.registry import get_solver

    return COMPILED if getattr(get_solver(solver), "has_kernel", False) else PYTHON_API


def run_sweep_case(spec: SweepSpec, case: SweepCase, source: ScenarioSource) -> dict[str, Any]:
    """One closed loop at one grid point (on a worker); never raises.

    Returns {"row": ..., "files": {}}: the row holds every grid parameter as a column, the
    loop's drift, errors, iterations, status and (timed sweeps) its time."""
    start = time.perf_counter()
    point = dict(case.point)
    row: dict[str, Any] = {}
    try:
        sc = sweep_scenario(source, point)
        preset = point.get("preset", spec.preset)
        settings = {k: v for k, v in point.items() if k in SOLVER_PARAMS}
        tier = _tier(case.solver)
        if tier == COMPILED:  # compile (or load from the cache) outside the timed loop
            track(sc, case.solver, preset=preset, tier=tier, max_steps=20, **settings)
        tr = track(
            sc,
            case.solver,
            preset=preset,
            tier=tier,
            time_limit=spec.case_time_limit,
            **settings,
        )
        m = {k: v for k, v in tr.metrics().items() if k != "drift"}
        row.update(m)
        row["steps"] = sc.steps
        row["us_per_step"] = 1e6 * tr.total_time / max(1, sc.steps)
        row["tier"] = tier
        row["status"] = (
            "time_limit" if "time limit" in tr.message else ("failed" if tr.failed else "ok")
        )
        row["message"] = tr.message
        if not spec.timed:
            for col in _TIME_COLUMNS:
                row[col] = np.nan
    except Exception as exc:
        row = {
            "status": "error",
            "message": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=5),
        }
    row.update(case.fields())
    row["elapsed"] = time.perf_counter() - start
    return {"row": row, "files": {}}


def sweep_settings(spec: SweepSpec, sources: dict[str, ScenarioSource]) -> dict[str, Any]:
    """Everything that determines a sweep's results (its settings fingerprint)."""
    import platform

    from rmpbench.environment import package_versions
    from rmpbench.presets import load_preset

    s: dict[str, Any] = {}
    for name in spec.scenarios:
        s[f"scenario {name}: file sha256"] = sources[name].sha256
    s["grid"] = {k: list(v) for k, v in spec.grid.items()}
    s["solvers"] = list(spec.solvers)
    for key in ("preset", "repeats", "timed", "case_time_limit"):
        s[f"sweep {key}"] = getattr(spec, key)
    for preset in sorted({spec.preset, *spec.grid.get("preset", [])}):
        values = asdict(load_preset(preset))
        s[f"preset {preset}"] = {
            k: v for k, v in values.items() if k not in ("name", "description")
        }
    s.update({f"version {k}": v for k, v in package_versions().items()})
    s["version python"] = platform.python_version()
    return s


def sweep_table(rows: list[dict]) -> pd.DataFrame:
    """The tidy table: one row per case, the grid parameters as columns (named as in the
    grid), then scenario, solver, repeat, tier, status, metrics, host."""
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    params = [c for c in df.columns if c.startswith("param ")]
    df = df.rename(columns={c: c[6:] for c in params})
    params = [c[6:] for c in params]
    first = [*params, "scenario", "solver", "repeat", "tier", "status"]
    metrics = [
        "drift_norm",
        "max_position_error",
        "final_position_error",
        "iterations_mean",
        "iterations_max",
        "failed_steps",
        "joint_limit_violation",
        "velocity_limit_violation",
        "steps",
        "total_time",
        "us_per_step",
        "message",
        "host",
        "cpu",
        "key",
    ]
    cols = [c for c in [*first, *metrics] if c in df.columns]
    order = {k: i for i, k in enumerate(df["key"])} if "key" in df else None
    out = df[cols].copy()
    if order is not None:
        out = out.sort_values("key", key=lambda k: k.map(order))
    return out.reset_index(drop=True)


def plot_sweep(table: pd.DataFrame, grid: dict[str, list], folder: Path) -> list[Path]:
    """One figure per swept parameter: drift, max error and µs/step against it, one line per
    scenario and solver (and host, when there are several), median over the other parameters
    and the repeats."""
    from rmpbench.report.plotting import plt, save

    paths = []
    ok = table[table["status"] != "error"] if "status" in table else table
    if ok.empty:
        return paths
    panels = [("drift_norm", "‖θ(T) − θ(0)‖ [rad]"), ("max_position_error", "max ‖ε‖ [m]")]
    if ok.get("us_per_step") is not None and ok["us_per_step"].notna().any():
        panels.append(("us_per_step", "time per step [µs]"))
    hosts = ok["host"].nunique() if "host" in ok else 1
    for param in grid:
        if param not in ok:
            continue
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
        by = ["scenario", "solver", *(["host"] if hosts > 1 else [])]
        numeric = param != "preset"
        for ax, (col, label) in zip(axes[0], panels, strict=True):
            for name, sub in ok.groupby(by):
                line = sub.groupby(param)[col].median()
                if numeric:
                    line = line.sort_index()
                x = line.index.to_numpy() if numeric else np.arange(len(line))
                ax.plot(x, line.to_numpy(), "-o", ms=3, label=" · ".join(map(str, name)))
                if not numeric:
                    ax.set_xticks(x, line.index)
            positive = ok[col].dropna()
            if len(positive) and (positive > 0).all():
                ax.set_yscale("log")
            ax.set_xlabel(param)
            ax.set_ylabel(label)
        axes[0, 0].legend(fontsize=7)
        others = [p for p in grid if p != param]
        fig.suptitle(
            f"sweep over {param}" + (f" (median over {', '.join(others)})" if others else ""),
            fontsize=9,
        )
        safe = param.replace(".", "_")
        paths.append(save(fig, folder / f"sweep_{safe}.png"))
    return paths


def write_sweep_results(out: str | Path) -> pd.DataFrame:
    """results/sweep.{parquet,csv} and figures/sweep_<param>.png from the stored cases."""
    from rmpbench.results import write_results
    from rmpbench.store import Store

    out = Path(out)
    records = Store(out).records()
    table = sweep_table([r for r in records if r.get("kind") == "sweep"])
    write_results(out, {"sweep": table, "cases": pd.DataFrame(records)})
    settings = Store(out).stored_settings() or {}
    grid = settings.get("settings", {}).get("grid", {})
    plot_sweep(table, grid, out / "figures")
    return table


def execute_sweep(
    spec: SweepSpec,
    *,
    resume: bool = False,
    progress: Callable[[SweepCase, dict], None] | None = None,
    announce: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run every case of the sweep not yet finished (all unless ``resume``) into the store of
    ``spec.out``, on a local cluster of ``spec.jobs`` workers or on ``spec.scheduler``.

    Raises:
        rmpbench.store.StoreError: the folder holds other settings, is unwritable or in use.
        rmpbench.engine.EngineError: no scheduler, or no timing worker.
    """
    from rmpbench.engine import Task
    from rmpbench.runner import run_in_store, warm_up_tasks

    sources = spec.sources()

    def plan(todo, done, store, engine) -> list[Task]:
        tasks: list[Task] = []
        after: tuple[str, ...] = ()
        if engine.workers()[1] and todo:
            first = sweep_scenario(sources[todo[0].scenario], dict(todo[0].point))
            tasks, after = warm_up_tasks(first, [c.solver for c in todo], spec.preset)
        for c in todo:
            args = (spec, c, sources[c.scenario])
            timed, limit = spec.timed, spec.case_time_limit
            after_warm = after if timed else ()
            tasks.append(
                Task(c.key, run_sweep_case, args, timed, after_warm, info=c, time_limit=limit)
            )
        return tasks

    return run_in_store(
        spec.out,
        sweep_settings(spec, sources),
        asdict(spec),
        spec.solvers,
        spec.cases(),
        spec.jobs,
        spec.scheduler,
        plan,
        resume=resume,
        progress=progress,
        announce=announce,
        need_timing=spec.timed,
        worker_timeout=spec.worker_timeout,
    )


def sweep_frame(spec: SweepSpec) -> pd.DataFrame:
    """Run the sweep in this process (no cluster, no store) and return its tidy table; for
    studies inside rmpbench (the analysis's λ, τ, tol, κ sweeps)."""
    sources = spec.sources()
    rows = [run_sweep_case(spec, c, sources[c.scenario])["row"] for c in spec.cases()]
    return sweep_table(rows)
