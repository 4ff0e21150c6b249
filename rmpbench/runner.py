"""The case matrix of a run, its isolation of failures, the results store and resume.

A run is a list of independent cases:

- ``stream``: the subproblem stream of a scenario with its verified optima (needed by xval);
- ``track``: one closed-loop run of a scenario with a solver in one timing tier (repeated
  for timing): "compiled" for solvers with a kernel (no Python per step), "python-api" for
  every solver (one solve_qp call per step; the solver's own clock is recorded beside it,
  the "solver-internal" tier);
- ``xval``: a solver on the identical subproblem stream, every answer compared with x*.

Each finished case is written at once as one JSON file under ``cases/`` (written to a
temporary name, then renamed: a killed run never leaves a half-written case), its per-step
data as an .npz under ``steps/``. ``resume`` skips cases whose JSON exists. A case that raises
is recorded with status "error" and its message; the run goes on.
"""

from __future__ import annotations

import json
import os
import time
import tomllib
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.data import data_dir
from rmpbench.metrics import percentiles, shifted_geometric_mean
from rmpbench.registry import get_solver
from rmpbench.scenario import load_scenario, with_changes
from rmpbench.status import Status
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
}


def load_run_settings(name: str = "default") -> dict[str, Any]:
    """Read solvers/run/<name>.toml (the run's own settings)."""
    path = data_dir("solvers") / "run" / f"{name}.toml"
    with path.open("rb") as fh:
        raw = tomllib.load(fh).get("run", {})
    unknown = set(raw) - set(_RUN_KEYS)
    if unknown:
        raise ValueError(f"{path}: [run] has unknown keys {sorted(unknown)}")
    return {k: _RUN_KEYS[k](v) for k, v in raw.items()}


@dataclass(frozen=True)
class Case:
    """One unit of work; ``key`` names its result file."""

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


@dataclass
class RunConfig:
    """Everything a run needs, stored with its results."""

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
    jobs: int = 1
    quick: bool = False

    def cases(self) -> list[Case]:
        """The case matrix: streams first, then closed loops, then cross-validation.

        A solver with a compiled kernel runs ``repeats`` closed loops in the compiled tier
        and ``backend_repeats`` in the python-api tier; any other solver runs
        ``backend_repeats`` in the python-api tier.
        """
        out = [Case("stream", s) for s in self.scenarios]
        for s in self.scenarios:
            for solver in self.track_solvers:
                if getattr(get_solver(solver), "has_kernel", False):
                    out += [Case("track", s, solver, COMPILED, r) for r in range(self.repeats)]
                reps = self.backend_repeats
                out += [Case("track", s, solver, PYTHON_API, r) for r in range(reps)]
        out += [Case("xval", s, solver) for s in self.scenarios for solver in self.solvers]
        return out


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _save_npz_atomic(path: Path, **arrays) -> None:
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _scenario(config: RunConfig, name: str):
    sc = load_scenario(name)
    if config.tau is not None:
        sc = with_changes(sc, tau=config.tau)
    return sc


def _run_stream(config: RunConfig, case: Case, out: Path) -> dict:
    sc = _scenario(config, case.scenario)
    start = time.perf_counter()
    stream = subproblems(sc, stride=config.xval_stride)
    path = out / "streams" / f"{case.scenario}.npz"
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    stream.save(tmp)
    os.replace(tmp, path)
    return {
        "status": "ok",
        "problems": len(stream),
        "active_fraction": stream.active_fraction,
        "seconds": time.perf_counter() - start,
    }


def _run_track(config: RunConfig, case: Case, out: Path) -> dict:
    sc = _scenario(config, case.scenario)
    compiled = case.tier == COMPILED
    if compiled:
        # compile (or load from numba's cache) outside the timed loop
        short = with_changes(sc, T=20 * sc.tau)
        track(short, case.solver, preset=config.preset, tier=COMPILED)
        track(short, case.solver, preset=config.preset, tier=COMPILED, record_times=True)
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
    if case.repeat == 0:
        _save_npz_atomic(
            out / "steps" / f"{case.scenario}__{case.solver}__{case.tier}.npz",
            t=tr.t,
            theta=tr.theta,
            theta_dot=tr.theta_dot,
            r_desired=tr.r_desired,
            r_actual=tr.r_actual,
            status=tr.status,
            iterations=tr.iterations,
            step_time=tr.step_time,
            internal_time=tr.internal_time,
            q_min=tr.q_min,
            q_max=tr.q_max,
            qd_min=tr.qd_min,
            qd_max=tr.qd_max,
        )
    return row


def _run_xval(config: RunConfig, case: Case, out: Path) -> dict:
    stream = SubproblemStream.load(out / "streams" / f"{case.scenario}.npz")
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
    _save_npz_atomic(out / "steps" / f"xval__{case.scenario}__{case.solver}.npz", **arr)
    summary = along.summary()
    charged = np.where(along.passed, along.time_s, config.sgm_fail_time)
    internal = np.where(along.passed, along.internal_s, config.sgm_fail_time)
    return {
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


_RUNNERS = {"stream": _run_stream, "track": _run_track, "xval": _run_xval}


def run_case(config: RunConfig, case: Case) -> dict:
    """Run one case; never raises (an exception becomes status "error")."""
    out = Path(config.out)
    start = time.perf_counter()
    try:
        row = _RUNNERS[case.kind](config, case, out)
    except Exception as exc:
        row = {
            "status": "error",
            "message": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=5),
        }
    row.update(asdict(case))
    row["key"] = case.key
    row["elapsed"] = time.perf_counter() - start
    _write_atomic(out / "cases" / f"{case.key}.json", json.dumps(row, default=_json_default))
    return row


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def finished_keys(out: Path) -> set[str]:
    """Keys of the cases already written under ``out``."""
    return {p.stem for p in (out / "cases").glob("*.json")}


def load_cases(out: Path) -> list[dict]:
    """Every finished case's row."""
    return [json.loads(p.read_text()) for p in sorted((out / "cases").glob("*.json"))]


def prepare(config: RunConfig) -> Path:
    """Create the output folders and write the run's configuration."""
    for solver in config.solvers:
        get_solver(solver)
    out = Path(config.out)
    for sub in ("cases", "steps", "streams", "results", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    return out


def execute(config: RunConfig, *, resume: bool = False, progress=None) -> list[dict]:
    """Run every case not yet finished (all of them unless ``resume``), in order.

    ``progress`` is called with (case, row) after each case. With ``config.jobs`` > 1 cases of
    one kind run in parallel processes (streams first, then tracking and cross-validation).
    """
    from rmpbench.environment import environment

    out = prepare(config)
    _write_atomic(out / "config.json", json.dumps(asdict(config), indent=2))
    env_path = out / "environment.json"
    if not (resume and env_path.exists()):
        _write_atomic(env_path, json.dumps(environment(), indent=2))
    done = finished_keys(out) if resume else set()
    todo = [c for c in config.cases() if c.key not in done]
    rows = []
    if config.jobs <= 1:
        for case in todo:
            row = run_case(config, case)
            rows.append(row)
            if progress:
                progress(case, row)
        return rows
    streams = [c for c in todo if c.kind == "stream"]
    rest = [c for c in todo if c.kind != "stream"]
    with ProcessPoolExecutor(max_workers=config.jobs) as pool:
        for batch in (streams, rest):
            futures = {pool.submit(run_case, config, c): c for c in batch}
            for fut in as_completed(futures):
                row = fut.result()
                rows.append(row)
                if progress:
                    progress(futures[fut], row)
    return rows
