"""``rmpbench sweep``: closed loops over a grid of parameters, one tidy row per case.

The grid's parameters are those of :mod:`rmpbench.grid` (scenario, solver settings,
``preset``, ``robot.NAME``). Given on the command line (``--grid lam=0,2,4 --grid
tau=0.01,0.02``) or in a TOML file::

    [sweep]
    scenarios = ["four_petals"]     # names or paths
    solvers = ["E47", "daqp"]
    preset = "paper"
    repeats = 1                     # closed loops per grid point
    timed = true                    # false: untimed, on every worker, no time columns
    accuracy = false                # true: every solver on the stream at every point too
    case_time_limit = 120.0         # [s]

    [grid]
    lam = [0, 2, 4]
    tau = [0.01, 0.02]

A sweep is a run (:mod:`rmpbench.run`) of one case set over the grid: every case is one
closed loop (compiled tier for a solver with a kernel, else python-api), and with
``accuracy`` also the solver over the subproblem stream, scored against the verified
optimum. Everything is checked before any worker starts. The results go into the run
folder's store (resumable like a run) and :func:`sweep_table` makes the tidy table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from rmpbench.cases import CaseSettings, Kind, run_case
from rmpbench.data import Key, check_table, check_tables, read_toml
from rmpbench.errors import ConfigError
from rmpbench.grid import SOLVER_PARAMS, GridError, check_axis, points
from rmpbench.run import CaseSet, RunConfig
from rmpbench.scenario_set import ScenarioSet

#: [sweep] keys of a sweep file, checked by the one TOML checker (rmpbench.data).
SWEEP_KEYS: dict[str, Key] = {
    "scenarios": Key(list, item=str),
    "solvers": Key(list, item=str),
    "preset": Key(str),
    "repeats": Key(int, 1),
    "timed": Key(bool),
    "accuracy": Key(bool),
    "case_time_limit": Key(float, 0.0, open_low=True, unit="s"),
}
_TIME_COLUMNS = ("total_time", "us_per_step")


def load_sweep_file(path: str | Path) -> dict[str, Any]:
    """The [sweep] settings and the [grid] of a sweep TOML file, as SweepSpec keywords.

    Raises:
        ValueError: not UTF-8, not TOML, unknown keys or parameters, values of the wrong
            type (naming the file and the key).
    """
    raw = read_toml(path)
    where = str(path)
    check_tables(where, raw, ("sweep", "grid"))
    out = check_table(where, "sweep", raw.get("sweep", {}), SWEEP_KEYS)
    grid = raw.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"{where}: [grid] must be a table, got {grid!r}")
    try:
        out["grid"] = {k: check_axis(k, v) for k, v in grid.items()}
    except ValueError as exc:
        raise ConfigError(f"{where}: [grid] {exc}") from None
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
    accuracy: bool = False
    case_time_limit: float = 120.0
    out: str = "reports/sweep"
    jobs: int = 1
    scheduler: str | None = None
    worker_timeout: float | None = None
    scenario_files: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.grid:
            raise GridError("grid: a sweep needs at least one parameter (--grid NAME=V1,V2)")
        self.grid = {
            k: check_axis(k, list(v) if isinstance(v, tuple) else v) for k, v in self.grid.items()
        }
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ConfigError(f"repeats: must be an integer ≥ 1, got {self.repeats!r}")
        limit = self.case_time_limit
        if isinstance(limit, bool) or not isinstance(limit, int | float) or not limit > 0:
            raise ConfigError(f"case_time_limit: must be a number of seconds > 0, got {limit!r}")
        if not math.isfinite(limit):
            raise ConfigError(f"case_time_limit: must be finite, got {limit!r}")
        chosen = ScenarioSet(self.scenarios)
        self.scenarios = chosen.names
        self.scenario_files = {**chosen.files, **self.scenario_files}
        self._check_settings()

    def _check_settings(self) -> None:
        """Every swept solver setting must be one each solver of the sweep takes."""
        from rmpbench.registry import get_solver

        for name in (n for n in self.grid if n in SOLVER_PARAMS):
            ignore = []
            for solver in self.solvers:
                spec = getattr(get_solver(solver), "spec", None)
                if spec is None or name not in spec:
                    ignore.append(solver)
            if ignore:
                raise GridError(
                    f"grid: {name} is not a setting of {', '.join(ignore)}; sweep {name} with "
                    "solvers that take it (e.g. the PLPE methods), or sweep preset instead"
                )

    def config(self) -> RunConfig:
        """The sweep as a run: one case set over the grid's points."""
        chosen = ScenarioSet([self.scenario_files.get(n, n) for n in self.scenarios])
        case_set = CaseSet(
            "sweep",
            tuple(chosen.names),
            tuple(self.solvers),
            tuple(self.solvers) if self.accuracy else (),
            tuple(points(self.grid)),
            self.repeats,
            self.repeats,
            both_tiers=False,
            timed_loops=self.timed,
            timed_xval=False,
        )
        settings = CaseSettings(
            preset=self.preset,
            case_time_limit=float(self.case_time_limit),
            loop_budget=math.inf,
            xval_budget=math.inf,
            python_api_steps=0,
        )
        return RunConfig(
            scenarios=chosen.specs,
            case_sets=[case_set],
            settings=settings,
            out=self.out,
            kind="sweep",
            jobs=self.jobs,
            scheduler=self.scheduler,
            worker_timeout=self.worker_timeout,
            grid={k: list(v) for k, v in self.grid.items()},
        )

    def cases(self):
        """Every case of the sweep (see :meth:`RunConfig.cases`)."""
        return self.config().cases()


def front_config(
    scenarios: list[str],
    solvers: list[str],
    *,
    out: str,
    preset: str | None = None,
    **engine: Any,
) -> RunConfig:
    """``rmpbench sweep --front``: the run profile's time–accuracy front alone, on every
    scenario asked for (a run's front covers the profile's front scenarios; asked for by
    name here, all of them run); ``engine`` is run_config's jobs, scheduler and
    worker_timeout."""
    from rmpbench.run_config import run_config

    config = run_config(scenarios, solvers, out=out, preset=preset, paper=False, **engine)
    asked = tuple(config.scenarios)
    fronts = [replace(s, scenarios=asked) for s in config.case_sets if s.name == "front"]
    config.case_sets = fronts or config.case_sets[:1]
    config.kind = "front"
    return config


_FIRST = ["scenario", "solver", "repeat", "tier", "status"]
_METRICS = [
    "drift_norm",
    "max_position_error",
    "final_position_error",
    "iterations_mean",
    "iterations_max",
    "failed_steps",
    "joint_limit_violation",
    "velocity_limit_violation",
    "steps",
    "sampled",
    "total_time",
    "us_per_step",
    "success_rate",
    "x_error_worst",
    "x_error_p99",
    "message",
    "host",
    "cpu",
    "key",
]


def sweep_table(rows: list[dict]) -> pd.DataFrame:
    """The tidy table: one row per closed loop, the grid parameters as columns (named as in
    the grid), then scenario, solver, repeat, tier, status, metrics (with the stream's
    success rate and errors at the point, for a sweep with ``accuracy``), host."""
    loops = pd.DataFrame([r for r in rows if r.get("kind") == Kind.TRACK])
    if loops.empty:
        return pd.DataFrame()
    if "steps" in loops and "total_time" in loops:
        loops["us_per_step"] = 1e6 * loops["total_time"] / loops["steps"]
    if "timed" in loops:
        for col in _TIME_COLUMNS:
            loops.loc[~loops["timed"].fillna(True).astype(bool), col] = float("nan")
    xval = pd.DataFrame([r for r in rows if r.get("kind") == Kind.XVAL])
    if not xval.empty and "point" in xval:
        acc = xval[["scenario", "solver", "point", "success_rate", "x_error_worst", "x_error_p99"]]
        loops = loops.merge(acc, on=["scenario", "solver", "point"], how="left")
    params = [c for c in loops.columns if c.startswith("param ")]
    loops = loops.drop(columns=[c[6:] for c in params if c[6:] in loops.columns])
    loops = loops.rename(columns={c: c[6:] for c in params})
    cols = [c for c in [*(c[6:] for c in params), *_FIRST, *_METRICS] if c in loops.columns]
    order = {k: i for i, k in enumerate(loops["key"])} if "key" in loops else None
    out = loops[cols].copy()
    if order is not None:
        out = out.sort_values("key", key=lambda k: k.map(order))
    return out.reset_index(drop=True)


def sweep_frame(spec: SweepSpec) -> pd.DataFrame:
    """Run the sweep in this process (no cluster, no store) and return its tidy table; for
    studies inside rmpbench (the analysis's λ, τ, tol, κ sweeps)."""
    config = spec.config()
    sources = config.sources()
    results: dict[str, dict] = {}
    for case in config.cases():
        stream = results.get(case.stream_key) if case.kind == Kind.XVAL else None
        results[case.key] = run_case(config.settings, case, sources[case.scenario], stream)
    return sweep_table([r["row"] for r in results.values()])
